#pragma once
// `roadfuse score`: scores a folder of probability PNGs from any method against KITTI ground
// truth, like the devkit's evaluateRoad.py.
//
// For every GT file KITTI/training/gt_image_2/<cat>_road_<NNNNNN>.png the prediction
// PRED/<cat>_road_<NNNNNN>.png must exist (8-bit; colour PNGs are read as grey, as the
// devkit's cv2.imread(path, 0)) and have the GT's size. Lane GT (<cat>_lane_*) is ignored.
// In BEV mode each frame's calib KITTI/training/calib/<cat>_<NNNNNN>.txt must have
// Tr_cam_to_road; prediction and GT go through the devkit's BEV transform.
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
};

struct ScoreResult {
  std::vector<std::string> frame_ids;  // "um_000000", sorted
  RoadEvaluator perspective;
  RoadEvaluator bev;  // empty unless options.bev
};

// Throws std::runtime_error naming the file for a missing/unreadable prediction, a size
// mismatch, a missing GT folder or a calib without Tr_cam_to_road.
ScoreResult score_directory(const ScoreOptions& options);

// A fixed-width table: one row per category, columns MaxF AP PRE REC FPR FNR IoU (percent),
// the threshold and the frame count.
std::string metrics_table(const RoadEvaluator& evaluator);

// {"frames": [...], "perspective": {cat: metrics}, "bev": {...}} (fractions).
nlohmann::json score_json(const ScoreResult& result);

}  // namespace roadfuse::eval
