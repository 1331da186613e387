#pragma once
// The training cache: every sample the training code reads, preprocessed once at training
// resolution, in one flat binary file that a multi-epoch run maps into memory.
//
// Usage (training code):
//   data::CacheView cache = data::prepare(run_config.data);       // builds on first use
//   for (int i : cache.fold_train(k)) {                            // or cache.train(), ...
//     const float* x = cache.input(i);      // C x H x W float32, contiguous, channels in
//                                           // data.inputs order ("rgb" = 3 planes R, G, B)
//     const uint8_t* road = cache.road(i);  // H x W, 1 road / 0 not road
//     const uint8_t* valid = cache.valid(i);// H x W, 1 where the ground truth counts
//     cache.info(i).source, .category, .copy
//   }
//   // data.augment.mode == "online": a fresh random augmentation per epoch instead:
//   data::Sample s = cache.augmented(i, epoch_seed);
//
// What a sample is. For each source frame: resize to data.height x data.width (INTER_AREA for
// rgb, INTER_AREA for LiDAR maps when shrinking and INTER_LINEAR when enlarging, INTER_NEAREST_EXACT
// (centre-aligned) for masks), apply the augmentation plan of its
// copy (data/augment.h; parameters such as elastic_alpha are in training-resolution pixels), then
// normalise each modality (data/lidar_images.h normalize_modality). Offline mode stores
// augment.copies samples per train/val frame (copy 0 the original, copy 1 the mirror, ...);
// "online" and "none" store the original only. Test frames are always stored once, original.
// Sample indices run over source frames in sorted id order, copies in order.
//
// Index lists. test() has the test frames; fold_val(k) / fold_train(k) and val() / train() have
// every copy of the source frames on that side of the split (data/splits.h), so a frame's copies
// never cross a split. originals(list) keeps copy 0 only (e.g. to validate on unaugmented frames).
//
// On disk: cache_dir/<hash>/ with samples.bin (fixed-size records, see record_bytes()),
// splits.json (the split by source frame, readable) and index.json (layout and per-sample
// metadata). <hash> is cache_hash(data config) over the keys that change samples; a changed key
// gives a new folder. index.json is written last and atomically, and samples.bin is renamed into
// place before it, so a build that crashed midway has no index and is rebuilt, never used.
// Building is parallel over frames (OpenMP, nn::num_threads()) and the bytes do not depend on
// the thread count: each sample depends only on its frame, its copy index and the config.
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "data/augment.h"
#include "data/frame.h"
#include "data/frame_source.h"
#include "data/options.h"
#include "data/splits.h"

namespace roadfuse::data {

// The keys of the data section that change samples, canonical (sorted keys, numbers as doubles,
// root as an absolute path), plus the cache format version.
nlohmann::json cache_key(const DataOptions& options);
std::string cache_hash(const DataOptions& options);     // FNV-1a 64 of cache_key, 16 hex
std::string cache_dir_for(const DataOptions& options);  // data.cache_dir/<hash>

struct SampleInfo {
  std::string id;        // "um_000000" for copy 0, "um_000000_c03" for copy 3
  std::string source;    // source frame id
  std::string category;  // "um", "umm", "uu"
  int copy = 0;          // 0 = original
  bool test = false;     // in the held-out test set
};

// An owned sample (for online augmentation).
struct Sample {
  std::vector<float> input;  // C x H x W
  std::vector<uint8_t> road, valid;  // H x W
};

class CacheView {
 public:
  // Opens a complete cache folder; throws naming the folder when it is missing or incomplete.
  static CacheView open(const std::string& dir);
  // True when `dir` holds a complete cache (index present and consistent with samples.bin).
  static bool is_complete(const std::string& dir);

  const std::string& dir() const;
  int size() const;  // number of samples
  int channels() const;
  int height() const;
  int width() const;
  const std::vector<std::string>& inputs() const;
  std::size_t record_bytes() const;  // bytes per sample in samples.bin

  const float* input(int i) const;    // C x H x W float32
  const uint8_t* road(int i) const;   // H x W
  const uint8_t* valid(int i) const;  // H x W
  const SampleInfo& info(int i) const;

  const Splits& splits() const;
  const AugmentOptions& augment() const;
  int num_folds() const;
  const std::vector<int>& test() const;
  std::vector<int> trainval() const;
  std::vector<int> train() const;
  std::vector<int> val() const;
  std::vector<int> fold_train(int k) const;
  std::vector<int> fold_val(int k) const;
  std::vector<int> originals(const std::vector<int>& indices) const;

  // The sample with the online augmentation of (epoch_seed, source id) applied when
  // data.augment.mode is "online" and the sample is not a test sample; a plain copy otherwise.
  Sample augmented(int i, uint64_t epoch_seed) const;

 private:
  struct State;
  std::shared_ptr<const State> state_;
  std::vector<int> samples_of(const std::vector<std::string>& sources) const;
};

// Opens the cache for this data config, building it first when it is missing, incomplete, from
// another config, or (with source.fingerprint) from other files. `built` (optional) tells
// whether it was built now.
CacheView prepare(const DataOptions& options, const FrameSource& source, bool* built = nullptr);
CacheView prepare(const DataOptions& options, bool* built = nullptr);  // kitti_frame_source

}  // namespace roadfuse::data
