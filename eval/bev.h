#pragma once
// The KITTI road devkit's bird's-eye view (devkit_road/python/BirdsEyeView), which the KITTI
// server scores in.
//
// The grid: 0.05 m cells over x in [-10, 10] m (400 columns, left to right) and z in [6, 46] m
// (800 rows, row 0 the farthest: z = 45.975 m). Cell centres are x = -9.975 + 0.05 i and
// z = 45.975 - 0.05 j, taken to float32 as the devkit does.
// A cell's centre (X, 0, Z) on the road plane maps to the image through
// H = (P2 * R0_rect * inv(Tr_cam_to_road)) restricted to the columns X, Z, 1 (4x4 homogeneous
// forms of R0_rect and Tr_cam_to_road). With (u, v) = (h0/h2, h1/h2), the devkit treats
// (u, v) as 1-based: the cell is mapped when 1 <= u <= width and 1 <= v <= height, and takes
// the pixel (row floor(v) - 1, column floor(u) - 1). We keep exactly that. Unmapped cells are 0
// in every output, so a transformed validity mask marks them invalid.
// (We also require h2 > 0, the cell in front of the camera; the devkit does not check, but no
// cell of a real KITTI calib is behind the camera.)
#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

#include "eval/metrics.h"

namespace roadfuse::data {
struct Calib;
}

namespace roadfuse::eval {

struct BevGrid {
  double resolution = 0.05;
  double x_min = -10.0, x_max = 10.0;
  double z_min = 6.0, z_max = 46.0;
  int rows() const;  // round((z_max - z_min) / resolution) = 800
  int cols() const;  // round((x_max - x_min) / resolution) = 400
};

class BevTransform {
 public:
  BevTransform(const Eigen::Matrix<double, 3, 4>& P2, const Eigen::Matrix3d& R0_rect,
               const Eigen::Matrix<double, 3, 4>& Tr_cam_to_road, int image_width,
               int image_height, const BevGrid& grid = {});
  // Throws naming `calib_name` when the calib has no Tr_cam_to_road.
  BevTransform(const data::Calib& calib, int image_width, int image_height,
               const std::string& calib_name = "calib", const BevGrid& grid = {});

  int rows() const { return grid_.rows(); }
  int cols() const { return grid_.cols(); }
  int image_width() const { return image_width_; }
  int image_height() const { return image_height_; }
  // Road-plane (X, Z, 1) to homogeneous image (u, v, w).
  const Eigen::Matrix3d& homography() const { return homography_; }
  // CV_8U rows x cols, 1 where the cell maps inside the image.
  const cv::Mat& mapped() const { return mapped_; }
  int64_t mapped_cells() const { return mapped_cells_; }
  // Source pixel index (row * image_width + column) of a cell, or -1 when unmapped.
  int32_t source_index(int row, int col) const { return lookup_[size_t(row) * cols() + col]; }

  // Nearest-pixel lookup of any image of the calib's size (any depth, any channel count);
  // unmapped cells are 0. `what` names the image in error messages.
  cv::Mat to_bev(const cv::Mat& perspective, const std::string& what = "image") const;

 private:
  void build(const Eigen::Matrix<double, 3, 4>& P2, const Eigen::Matrix3d& R0_rect,
             const Eigen::Matrix<double, 3, 4>& Tr_cam_to_road);

  BevGrid grid_;
  int image_width_, image_height_;
  Eigen::Matrix3d homography_;
  std::vector<int32_t> lookup_;
  cv::Mat mapped_;
  int64_t mapped_cells_ = 0;
};

// Scores one image in BEV: probability, road and valid go through the same lookup, and unmapped
// cells are invalid.
void add_in_bev(RoadEvaluator& evaluator, const BevTransform& bev, const cv::Mat& probability,
                const cv::Mat& road, const cv::Mat& valid, const std::string& category,
                const std::string& what = "image");

}  // namespace roadfuse::eval
