#pragma once
// Leak-free splits of a dataset by SOURCE frame id: a held-out test set, cross-validation folds
// and a plain train/val split of the rest. Augmented copies are assigned through their source
// (see data/cache.h), so no copy of a frame is ever in another fold than its source, or in test.
//
// Rules (all deterministic from data.seed; independent of the order of the input ids):
// - data.max_frames > 0 keeps the first max_frames ids in sorted order.
// - The test set has data.test_frames frames when the dataset has at least 289 frames (KITTI
//   road's training set, for which 89 is the thesis' choice). A smaller dataset keeps the same
//   ratio: round(test_frames * N / 289) frames (e.g. 31 of 100). Errors when that gives no test
//   frame (3 of 12 frames rounds to 0) or leaves fewer than max(folds, 2) frames for training.
// - Test frames, folds and the validation set are stratified by category ("um", "umm", "uu",
//   the part of the id before the first '_'): each category gets its proportional share, the
//   remainders going to the categories with the largest fractional shares (then in name order).
// - data.folds >= 2 deals the remaining frames of each category, shuffled, round-robin into the
//   folds (fold sizes, and per-category counts, differ by at most one); folds = 0 means none.
// - The train/val split draws round(val_fraction * N_trainval) validation frames (at least one
//   each), stratified, independently of the folds.
// Every list is sorted by id.
#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace roadfuse::data {

struct Splits {
  int64_t seed = 0;
  std::vector<std::string> test, trainval;
  std::vector<std::vector<std::string>> folds;  // partition of trainval
  std::vector<std::string> train, val;          // partition of trainval
  // Training frames of fold k: trainval minus folds[k] (sorted).
  std::vector<std::string> fold_train(int k) const;
};

struct SplitOptions {
  int64_t seed = 0;
  int test_frames = 89;
  int folds = 5;
  double val_fraction = 0.3;
  int max_frames = 0;
};

// The size of the KITTI road training set that data.test_frames refers to.
inline constexpr int kReferenceFrames = 289;

// "umm_000012" -> "umm"; throws when the id has no '_' or an empty category.
std::string category_of(const std::string& frame_id);

// Sorted ids, truncated to max_frames when max_frames > 0; throws on a duplicate id.
std::vector<std::string> select_frames(std::vector<std::string> frame_ids, int max_frames);

// The test-set size for a dataset of n frames (the scaling rule above, before the error checks).
int scaled_test_frames(int test_frames, int n_frames);
// The test frames of a dataset of n frames (after data.max_frames): scaled_test_frames, checked.
// The one rule of the test set's size, used by make_splits on the frames it has and by
// check_data_options on data.max_frames: at least 1 test frame and max(folds, 2) frames left;
// else an error starting "data.test_frames: " that gives the scaled count and how it was scaled.
int test_frame_count(const SplitOptions& options, int n_frames);

Splits make_splits(const std::vector<std::string>& frame_ids, const SplitOptions& options);

nlohmann::json splits_to_json(const Splits& splits);
// `origin` names the file in error messages.
Splits splits_from_json(const nlohmann::json& json, const std::string& origin);
// Written atomically (nn::write_file_atomic), pretty-printed so the test list is easy to read.
void save_splits(const std::string& path, const Splits& splits);
Splits load_splits(const std::string& path);

}  // namespace roadfuse::data
