#include "eval/bev.h"

namespace roadfuse::eval {

void add_in_bev(RoadEvaluator& evaluator, const BevTransform& bev, const cv::Mat& probability,
                const cv::Mat& road, const cv::Mat& valid, const std::string& category,
                const std::string& what) {
  // The devkit transforms the 8-bit PNG, so quantise before the lookup.
  cv::Mat bytes = quantise_probability(probability, what);
  evaluator.add(bev.to_bev(bytes, what), bev.to_bev(road, what + " (road)"),
                bev.to_bev(valid, what + " (valid)"), category, what + " (BEV)");
}

}  // namespace roadfuse::eval
