#pragma once
// Per-frame scores of one scoring pass over the test frames, for the paired bootstrap
// (eval/statistics.h) and for galleries of the worst frames.
//
// Two files per fold folder, both written atomically:
// - per_frame.csv, for people: one row per frame and view,
//     frame,category,view,threshold,tp,fp,fn,positives,f1_pct,precision_pct,recall_pct
//   at the fold's MaxF threshold of that view (the pooled "all" operating point; threshold is
//   k/255 with 4 decimals), percent with 6 decimals. precision = TP/(TP+FP), recall =
//   TP/positives, F1 = 2PR/(P+R), each 0 where its denominator is 0 (as eval/metrics.h).
// - per_frame_counts.json, for programs: each frame's counts of valid road and non-road pixels
//   per probability byte (RoadHistogram) in both views, from which any threshold's TP/FP/FN
//   and any pooled MaxF follow. Compact JSON, frames in scoring order:
//     {"format": "roadfuse per-frame counts", "version": 1, "thresholds": 256,
//      "frames": [{"frame": id, "category": c, "perspective": {"road": [256], "non_road": [256]},
//                  "bev": {...} (only where the frame has BEV)}]}
#include <nlohmann/json.hpp>

#include <optional>
#include <string>
#include <vector>

#include "eval/metrics.h"
#include "eval/statistics.h"

namespace roadfuse::eval {

struct FrameCounts {
  std::string frame;     // frame id
  std::string category;  // "um", "umm", "uu", ...
  RoadHistogram perspective;
  std::optional<RoadHistogram> bev;  // when scored in BEV
};

// One frame's scores at threshold byte k (a pixel is road when its byte >= k).
struct FrameScore {
  int64_t tp = 0, fp = 0, fn = 0, positives = 0;
  double precision = 0, recall = 0, f1 = 0;
};
FrameScore frame_score(const RoadHistogram& histogram, int threshold_byte);

// The CSV above. bev_threshold_byte is needed when a frame has BEV counts (else throws).
std::string per_frame_csv(const std::vector<FrameCounts>& frames, int perspective_threshold_byte,
                          std::optional<int> bev_threshold_byte = std::nullopt);
void write_per_frame_csv(const std::string& path, const std::vector<FrameCounts>& frames,
                         int perspective_threshold_byte, std::optional<int> bev_threshold_byte = std::nullopt);

nlohmann::json frame_counts_to_json(const std::vector<FrameCounts>& frames);
// Throws std::runtime_error naming `what` and the field that is missing or wrong (a negative
// count, an array of another length than 256, an unknown format or version).
std::vector<FrameCounts> frame_counts_from_json(const nlohmann::json& j, const std::string& what);
void write_frame_counts(const std::string& path, const std::vector<FrameCounts>& frames);
std::vector<FrameCounts> read_frame_counts(const std::string& path);

// The file names inside a fold folder.
inline constexpr const char* kPerFrameCsv = "per_frame.csv";
inline constexpr const char* kPerFrameCounts = "per_frame_counts.json";

// One view's histograms ("perspective" or "bev"); frames without that view are left out.
std::vector<FrameHistogram> view_frames(const std::vector<FrameCounts>& frames, const std::string& view);

// Each frame's counts summed over folds (the folds of one model, scored on the same test
// frames), sorted by frame id. Every fold must hold the same frames with the same ground
// truth, else std::invalid_argument naming the fold and frame. `what` names the model.
std::vector<FrameHistogram> sum_over_folds(const std::vector<std::vector<FrameHistogram>>& folds,
                                           const std::string& what);

}  // namespace roadfuse::eval
