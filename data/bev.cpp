#include "data/bev.h"

#include <Eigen/LU>

#include <algorithm>
#include <limits>

#include <cmath>
#include <cstring>
#include <stdexcept>

namespace roadfuse::data {

int BevGrid::rows() const {
  return static_cast<int>(std::lround((z_max - z_min) / resolution));
}

int BevGrid::cols() const {
  return static_cast<int>(std::lround((x_max - x_min) / resolution));
}

BevTransform::BevTransform(const Eigen::Matrix<double, 3, 4>& P2, const Eigen::Matrix3d& R0_rect,
                           const Eigen::Matrix<double, 3, 4>& Tr_cam_to_road, int image_width,
                           int image_height, const BevGrid& grid)
    : grid_(grid), image_width_(image_width), image_height_(image_height) {
  build(P2, R0_rect, Tr_cam_to_road);
}

BevTransform::BevTransform(const Calib& calib, int image_width, int image_height,
                           const std::string& calib_name, const BevGrid& grid)
    : grid_(grid), image_width_(image_width), image_height_(image_height) {
  if (!calib.Tr_cam_to_road)
    throw std::runtime_error(calib_name +
                             ": key 'Tr_cam_to_road': missing, needed for the bird's-eye view");
  build(calib.P2, calib.R0_rect, *calib.Tr_cam_to_road);
}

void BevTransform::build(const Eigen::Matrix<double, 3, 4>& P2, const Eigen::Matrix3d& R0_rect,
                         const Eigen::Matrix<double, 3, 4>& Tr_cam_to_road) {
  if (image_width_ <= 0 || image_height_ <= 0)
    throw std::runtime_error("BevTransform: image size must be positive, got " +
                             std::to_string(image_width_) + "x" + std::to_string(image_height_));
  if (grid_.resolution <= 0 || grid_.x_max <= grid_.x_min || grid_.z_max <= grid_.z_min)
    throw std::runtime_error("BevTransform: empty grid");

  Eigen::Matrix4d rect = Eigen::Matrix4d::Identity();
  rect.topLeftCorner<3, 3>() = R0_rect;
  Eigen::Matrix4d cam_to_road = Eigen::Matrix4d::Identity();
  cam_to_road.topRows<3>() = Tr_cam_to_road;
  Eigen::FullPivLU<Eigen::Matrix4d> lu(cam_to_road);
  if (!lu.isInvertible()) throw std::runtime_error("BevTransform: Tr_cam_to_road is singular");
  Eigen::Matrix<double, 3, 4> road_to_image = P2 * rect * lu.inverse();
  homography_.col(0) = road_to_image.col(0);  // X
  homography_.col(1) = road_to_image.col(2);  // Z (the road plane is Y = 0)
  homography_.col(2) = road_to_image.col(3);  // 1

  const int n_rows = rows(), n_cols = cols();
  lookup_.assign(size_t(n_rows) * n_cols, -1);
  mapped_ = cv::Mat::zeros(n_rows, n_cols, CV_8U);
  mapped_cells_ = 0;

  // Cell centres as numpy.arange makes them (start + i * delta with delta = (start+step)-start),
  // then to float32 as the devkit's astype('f4').
  const double res = grid_.resolution;
  const double x_start = grid_.x_min + res / 2, x_delta = (x_start + res) - x_start;
  const double z_start = grid_.z_max - res / 2, z_delta = (z_start - res) - z_start;
  for (int j = 0; j < n_rows; ++j) {
    const double z = static_cast<float>(z_start + j * z_delta);
    for (int i = 0; i < n_cols; ++i) {
      const double x = static_cast<float>(x_start + i * x_delta);
      Eigen::Vector3d h = homography_ * Eigen::Vector3d(x, z, 1.0);
      if (!(h.z() > 0)) continue;
      const double u = h.x() / h.z(), v = h.y() / h.z();
      if (!(v >= 1 && u >= 1 && v <= image_height_ && u <= image_width_)) continue;
      const int col = static_cast<int>(u) - 1, row = static_cast<int>(v) - 1;
      lookup_[size_t(j) * n_cols + i] = row * image_width_ + col;
      mapped_.at<uint8_t>(j, i) = 1;
      ++mapped_cells_;
    }
  }
}

cv::Mat BevTransform::to_bev(const cv::Mat& perspective, const std::string& what) const {
  if (perspective.empty()) throw std::runtime_error(what + ": empty image for the BEV transform");
  if (perspective.cols != image_width_ || perspective.rows != image_height_)
    throw std::runtime_error(what + ": image is " + std::to_string(perspective.cols) + "x" +
                             std::to_string(perspective.rows) + " but the BEV transform expects " +
                             std::to_string(image_width_) + "x" + std::to_string(image_height_));
  cv::Mat src = perspective.isContinuous() ? perspective : perspective.clone();
  cv::Mat out = cv::Mat::zeros(rows(), cols(), perspective.type());
  const size_t pixel_bytes = src.elemSize();
  const uint8_t* in = src.ptr<uint8_t>(0);
  uint8_t* dst = out.ptr<uint8_t>(0);
  if (pixel_bytes == 1) {  // masks and probability bytes: the common case
    for (size_t cell = 0; cell < lookup_.size(); ++cell) {
      const int32_t s = lookup_[cell];
      if (s >= 0) dst[cell] = in[s];
    }
    return out;
  }
  for (size_t cell = 0; cell < lookup_.size(); ++cell) {
    const int32_t s = lookup_[cell];
    if (s >= 0) std::memcpy(dst + cell * pixel_bytes, in + size_t(s) * pixel_bytes, pixel_bytes);
  }
  return out;
}

cv::Mat BevTransform::to_perspective(const cv::Mat& bev, const std::string& what) const {
  if (bev.rows != rows() || bev.cols != cols())
    throw std::runtime_error(what + ": is " + std::to_string(bev.cols) + "x" + std::to_string(bev.rows) +
                             " but the BEV grid is " + std::to_string(cols()) + "x" + std::to_string(rows()));
  cv::Mat src = bev.isContinuous() ? bev : bev.clone();
  cv::Mat out = cv::Mat::zeros(image_height_, image_width_, bev.type());
  const size_t pixel_bytes = src.elemSize();
  const Eigen::Matrix3d inverse = homography_.inverse();
  const double res = grid_.resolution;
  for (int r = 0; r < image_height_; ++r) {
    uint8_t* dst = out.ptr<uint8_t>(r);
    for (int c = 0; c < image_width_; ++c) {
      const Eigen::Vector3d g = inverse * Eigen::Vector3d(c + 1.5, r + 1.5, 1.0);
      if (!(std::abs(g.z()) > 0)) continue;
      const double x = g.x() / g.z(), z = g.y() / g.z();
      // The ray must meet the plane in front of the camera: the homography of that plane point
      // has a positive w, as build() requires of every mapped cell.
      if (!((homography_.row(2) * Eigen::Vector3d(x, z, 1.0)).value() > 0)) continue;
      const double i = std::floor((x - grid_.x_min) / res), j = std::floor((grid_.z_max - z) / res);
      if (!(i >= 0 && j >= 0 && i < cols() && j < rows())) continue;
      std::memcpy(dst + size_t(c) * pixel_bytes, src.ptr<uint8_t>(int(j)) + size_t(i) * pixel_bytes,
                  pixel_bytes);
    }
  }
  return out;
}

BevGrid bev_grid(double cell_m) {
  check_bev_cell(cell_m);
  BevGrid grid;
  grid.resolution = cell_m;
  return grid;
}

void check_bev_cell(double cell_m) {
  if (!(cell_m > 0 && cell_m <= 2))
    throw std::runtime_error("data.bev.cell_m: must be in (0, 2] metres, got " + std::to_string(cell_m));
  const BevGrid devkit;
  for (const double side : {devkit.x_max - devkit.x_min, devkit.z_max - devkit.z_min}) {
    const double cells = side / cell_m;
    if (std::abs(cells - std::round(cells)) > 1e-6)
      throw std::runtime_error("data.bev.cell_m: " + std::to_string(cell_m) +
                               " m cells do not tile the devkit's 20 m x 40 m grid (20 / cell_m must be a "
                               "whole number, e.g. 0.05, 0.1, 0.2, 0.25, 0.5)");
  }
}

Eigen::Matrix4d velo_to_road(const Calib& calib, const std::string& calib_name) {
  if (!calib.Tr_cam_to_road)
    throw std::runtime_error(calib_name + ": key 'Tr_cam_to_road': missing, needed for the bird's-eye view");
  Eigen::Matrix4d velo_to_cam = Eigen::Matrix4d::Identity();
  velo_to_cam.topRows<3>() = calib.Tr_velo_to_cam;
  Eigen::Matrix4d cam_to_road = Eigen::Matrix4d::Identity();
  cam_to_road.topRows<3>() = *calib.Tr_cam_to_road;
  return cam_to_road * velo_to_cam;
}

cv::Mat LidarBev::stacked() const {
  cv::Mat out;
  cv::merge(std::vector<cv::Mat>{height_max, height_min, intensity, density, height_var, empty}, out);
  return out;
}

LidarBev make_lidar_bev(const PointCloud& cloud, const Calib& calib, const BevGrid& grid,
                        const std::string& calib_name) {
  const Eigen::Matrix4d to_road = velo_to_road(calib, calib_name);
  const int n_rows = grid.rows(), n_cols = grid.cols();
  const size_t cells = size_t(n_rows) * n_cols;
  // Per point its cell (or -1) and height; then per cell sums in point order (two passes for the
  // variance, as numpy's var: the mean first, then the mean squared deviation).
  std::vector<int64_t> cell_of(cloud.size(), -1);
  std::vector<double> height(cloud.size(), 0.0);
  for (size_t p = 0; p < cloud.size(); ++p) {
    const Eigen::Vector4d r = to_road * Eigen::Vector4d(cloud.x(p), cloud.y(p), cloud.z(p), 1.0);
    const double i = std::floor((r.x() - grid.x_min) / grid.resolution);
    const double j = std::floor((grid.z_max - r.z()) / grid.resolution);
    if (!(i >= 0 && j >= 0 && i < n_cols && j < n_rows)) continue;
    cell_of[p] = int64_t(j) * n_cols + int64_t(i);
    height[p] = -r.y();
  }
  std::vector<int> count(cells, 0);
  std::vector<double> sum_h(cells, 0.0), sum_i(cells, 0.0), sum_sq(cells, 0.0);
  std::vector<double> max_h(cells, -std::numeric_limits<double>::infinity());
  std::vector<double> min_h(cells, std::numeric_limits<double>::infinity());
  for (size_t p = 0; p < cloud.size(); ++p) {
    const int64_t c = cell_of[p];
    if (c < 0) continue;
    ++count[c];
    sum_h[c] += height[p];
    sum_i[c] += cloud.intensity(p);
    max_h[c] = std::max(max_h[c], height[p]);
    min_h[c] = std::min(min_h[c], height[p]);
  }
  for (size_t p = 0; p < cloud.size(); ++p) {
    const int64_t c = cell_of[p];
    if (c < 0) continue;
    const double d = height[p] - sum_h[c] / count[c];
    sum_sq[c] += d * d;
  }
  LidarBev out;
  for (cv::Mat* m : {&out.height_max, &out.height_min, &out.intensity, &out.density, &out.height_var, &out.empty})
    *m = cv::Mat::zeros(n_rows, n_cols, CV_32F);
  for (size_t c = 0; c < cells; ++c) {
    const int j = int(c / n_cols), i = int(c % n_cols);
    if (count[c] == 0) {
      out.empty.at<float>(j, i) = 1.0f;
      continue;
    }
    out.height_max.at<float>(j, i) = float(max_h[c]);
    out.height_min.at<float>(j, i) = float(min_h[c]);
    out.intensity.at<float>(j, i) = float(sum_i[c] / count[c]);
    out.density.at<float>(j, i) = float(std::log1p(double(count[c])));
    out.height_var.at<float>(j, i) = float(sum_sq[c] / count[c]);
  }
  return out;
}

}  // namespace roadfuse::data
