#pragma once
// Scoring in the KITTI road devkit's bird's-eye view. The grid and the transform are
// data::BevGrid and data::BevTransform (data/bev.h, where BEV models read their inputs too),
// named here as before.
#include <opencv2/core.hpp>

#include <string>

#include "data/bev.h"
#include "eval/metrics.h"

namespace roadfuse::eval {

using data::BevGrid;
using data::BevTransform;

// Scores one image in BEV: probability, road and valid go through the same lookup, and unmapped
// cells are invalid.
void add_in_bev(RoadEvaluator& evaluator, const BevTransform& bev, const cv::Mat& probability,
                const cv::Mat& road, const cv::Mat& valid, const std::string& category,
                const std::string& what = "image");

}  // namespace roadfuse::eval
