#pragma once
// `roadfuse score`: scores a folder of probability PNGs from any method against KITTI ground
// truth, like the devkit's evaluateRoad.py.
//
// For every GT file KITTI/training/gt_image_2/<cat>_road_<NNNNNN>.png the prediction
// PRED/<cat>_road_<NNNNNN>.png must exist, be one grey channel (read_prediction) and have the
// GT's size. Lane GT (<cat>_lane_*) is ignored, unless target is "lane": then only the ego-lane
// GT um_lane_<NNNNNN>.png is scored, against PRED/um_lane_<NNNNNN>.png, as category um_lane.
// In BEV mode each frame's calib KITTI/training/calib/<cat>_<NNNNNN>.txt must have
// Tr_cam_to_road; prediction and GT go through the devkit's BEV transform (with pred_in_bev, the
// GT alone: the predictions are BEV images of the devkit's grid).
#include <nlohmann/json.hpp>

#include <map>
#include <string>
#include <vector>

#include "eval/metrics.h"

namespace roadfuse::eval {

struct ScoreOptions {
  std::string pred_dir;
  std::string kitti_dir;  // holds training/gt_image_2 (and training/calib for BEV)
  bool bev = false;
  // The predictions are already in BEV (400x800, as `predict --bev` writes them for the KITTI
  // server): only the GT goes through the transform, and only the BEV view is scored.
  bool pred_in_bev = false;
  std::string target = "road";  // or "lane": um_lane_* (data.target)
};

struct ScoreResult {
  std::vector<std::string> frame_ids;  // "um_000000", sorted
  RoadEvaluator perspective;
  RoadEvaluator bev;  // empty unless options.bev
};

// A prediction PNG as CV_8U probability bytes (threshold k/255 <=> byte >= k):
// - 8-bit grey: as is (probability = value/255, as the devkit).
// - 16-bit grey: probability = value/65535, so the byte is value / 257 (exact, 65535 = 255*257).
//   A 16-bit file whose largest value is 1..255 is an error: those are 0-255 probabilities
//   written to a 16-bit PNG and would score as (almost) 0.
// Anything else (colour, grey+alpha, float, signed) is an error naming the file and its type;
// colour is not converted to grey (the devkit's cv2.imread(path, 0) would do so silently).
cv::Mat read_prediction(const std::string& path);

// Throws std::runtime_error naming the file for a missing/unreadable prediction, a size
// mismatch, a missing GT folder or a calib without Tr_cam_to_road.
ScoreResult score_directory(const ScoreOptions& options);

// A fixed-width table: one row per category, columns MaxF AP PRE REC FPR FNR IoU (percent),
// the threshold and the frame count.
std::string metrics_table(const RoadEvaluator& evaluator);

// {"frames": [...], "perspective": {cat: metrics}, "bev": {...}} (fractions).
nlohmann::json score_json(const ScoreResult& result);

}  // namespace roadfuse::eval
