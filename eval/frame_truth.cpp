// Ground truth per frame and devkit bytes (eval/frame_truth.h).
#include "eval/frame_truth.h"

#include <opencv2/imgproc.hpp>

#include "data/calib.h"
#include "eval/bev.h"
#include "eval/metrics.h"

namespace roadfuse::eval {

void load_frame_truth(FrameTruth& truth, const data::KittiLayout& layout, const std::string& id, bool bev,
                      bool require_bev) {
  if (truth.road.empty())
    data::read_road_gt(layout.gt_path(id), truth.road, truth.valid,
                       layout.target == "lane" ? "ego-lane ground truth" : "road ground truth");
  if (bev && !truth.bev_looked_up) {
    const data::Calib calib = data::read_calib(layout.calib_path(id));
    if (calib.Tr_cam_to_road || require_bev) {
      // Without Tr_cam_to_road the transform throws, naming the calib file and key.
      truth.bev = std::make_shared<const BevTransform>(calib, truth.road.cols, truth.road.rows,
                                                       layout.calib_path(id));
      truth.bev_road = truth.bev->to_bev(truth.road, id + " (road)");
      truth.bev_valid = truth.bev->to_bev(truth.valid, id + " (valid)");
      truth.has_bev = true;
    }
    truth.bev_looked_up = true;
  }
}

cv::Mat devkit_bytes(const cv::Mat& probability, cv::Size frame_size, const std::string& what) {
  cv::Mat full;
  cv::resize(probability, full, frame_size, 0, 0, cv::INTER_LINEAR);
  return quantise_probability(cv::min(cv::max(full, 0.0), 1.0), what);
}

}  // namespace roadfuse::eval
