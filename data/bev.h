#pragma once
// The KITTI road devkit's bird's-eye view (devkit_road/python/BirdsEyeView), which the KITTI
// server scores in, and the LiDAR grid of bird's-eye-view models (data.view "bev") on it.
//
// The grid: 0.05 m cells over x in [-10, 10] m (400 columns, left to right) and z in [6, 46] m
// (800 rows, row 0 the farthest: z = 45.975 m). Cell centres are x = -9.975 + 0.05 i and
// z = 45.975 - 0.05 j, taken to float32 as the devkit does. A coarser grid (data.bev.cell_m)
// covers the same area with cells of another size.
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

#include "data/calib.h"
#include "data/pointcloud.h"

namespace roadfuse::data {

struct BevGrid {
  double resolution = 0.05;
  double x_min = -10.0, x_max = 10.0;
  double z_min = 6.0, z_max = 46.0;
  int rows() const;  // round((z_max - z_min) / resolution) = 800
  int cols() const;  // round((x_max - x_min) / resolution) = 400
};

// The devkit's grid with cells of `cell_m` metres (data.bev.cell_m). Throws unless the cells
// tile the 20 m x 40 m area exactly (20 / cell_m a whole number, 0 < cell_m <= 2); errors start
// with "data.bev.cell_m".
BevGrid bev_grid(double cell_m);
void check_bev_cell(double cell_m);

class BevTransform {
 public:
  BevTransform(const Eigen::Matrix<double, 3, 4>& P2, const Eigen::Matrix3d& R0_rect,
               const Eigen::Matrix<double, 3, 4>& Tr_cam_to_road, int image_width,
               int image_height, const BevGrid& grid = {});
  // Throws naming `calib_name` when the calib has no Tr_cam_to_road.
  BevTransform(const Calib& calib, int image_width, int image_height,
               const std::string& calib_name = "calib", const BevGrid& grid = {});

  const BevGrid& grid() const { return grid_; }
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

  // The way back, for a model that predicts in BEV: each image pixel's centre (1-based devkit
  // coordinates u = column + 1.5, v = row + 1.5) goes through the inverse homography to the road
  // plane and takes the cell it falls in; pixels whose ray misses the grid (above the horizon,
  // beyond 46 m, outside +-10 m) are 0. `bev` is rows x cols of this grid, any type.
  cv::Mat to_perspective(const cv::Mat& bev, const std::string& what = "BEV map") const;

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

// velodyne [x y z 1] -> road frame (X, Y, Z, 1), the frame of the devkit's grid: Y is 0 on the
// road plane and points down, so a point's height above the road is -Y. The road frame hangs on
// the camera frame the devkit's homography inverts Tr_cam_to_road into (R0_rect comes after
// it), so this is Tr_cam_to_road * Tr_velo_to_cam: a point on the road plane then lands in the
// cell whose centre maps to the pixel the point projects to (P2 * R0_rect * Tr_velo_to_cam).
// Throws naming `calib_name` without Tr_cam_to_road.
Eigen::Matrix4d velo_to_road(const Calib& calib, const std::string& calib_name = "calib");

// The LiDAR grid of a BEV model, rows x cols CV_32F maps of the grid in raw units. A point goes
// to the cell (column floor((X - x_min) / cell), row floor((z_max - Z) / cell)) of its road-frame
// X, Z; h = -Y is its height above the road plane. Every point of the scan counts, whatever its
// height. Per cell with n points:
//   height_max, height_min: max and min h (m); intensity: mean reflectance;
//   density: ln(1 + n); height_var: the population variance of h (m^2, 0 for one point);
//   empty: 1 when n = 0 (then every other map is 0), else 0.
struct LidarBev {
  cv::Mat height_max, height_min, intensity, density, height_var, empty;
  // The six as one CV_32FC6 map in that order: the modality "lidar_bev" (data/modality.h).
  cv::Mat stacked() const;
};
LidarBev make_lidar_bev(const PointCloud& cloud, const Calib& calib, const BevGrid& grid,
                        const std::string& calib_name = "calib");

}  // namespace roadfuse::data
