#pragma once
// A frame's full-resolution ground truth and its bird's-eye view, read once, and a network's
// probability as the bytes the KITTI devkit reads: what every command that scores frames
// (eval, cv, ensemble, robustness, score) shares.
#include <opencv2/core.hpp>

#include <map>
#include <memory>
#include <string>

#include "data/kitti.h"

namespace roadfuse::data {
class BevTransform;
}

namespace roadfuse::eval {

using data::BevTransform;

// A frame's ground truth and (when BEV is asked and its calib has Tr_cam_to_road) its BEV
// transform and ground truth in BEV. Constant per frame, so a caller scoring the same frames many
// times (the robustness benchmark) keeps them in a FrameTruthCache; the scores are the same.
struct FrameTruth {
  cv::Mat road, valid;
  bool has_bev = false;                     // looked up (bev asked) and the calib allows it
  bool bev_looked_up = false;
  std::shared_ptr<const BevTransform> bev;  // when has_bev
  cv::Mat bev_road, bev_valid;              // the ground truth in BEV, when has_bev
};
using FrameTruthCache = std::map<std::string, FrameTruth>;  // by frame id, one dataset root

// Fills what `truth` lacks: the ground truth of frame `id` (layout.gt_path) and, with `bev`, the
// transform of its calib (layout.calib_path). A calib without Tr_cam_to_road leaves has_bev
// false, or with `require_bev` throws naming the calib file.
void load_frame_truth(FrameTruth& truth, const data::KittiLayout& layout, const std::string& id, bool bev,
                      bool require_bev = false);

// A probability map at the network's resolution (CV_32F) as the devkit's 8-bit PNG of the frame
// would hold it: resized bilinearly to `frame_size`, clamped to [0, 1] and quantised
// (eval/metrics.h). `what` names the frame in errors (a NaN).
cv::Mat devkit_bytes(const cv::Mat& probability, cv::Size frame_size, const std::string& what);

}  // namespace roadfuse::eval
