#include "eval/bev.h"

#include <Eigen/LU>

#include <cmath>
#include <cstring>
#include <stdexcept>

#include "data/calib.h"

namespace roadfuse::eval {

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

BevTransform::BevTransform(const data::Calib& calib, int image_width, int image_height,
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

void add_in_bev(RoadEvaluator& evaluator, const BevTransform& bev, const cv::Mat& probability,
                const cv::Mat& road, const cv::Mat& valid, const std::string& category,
                const std::string& what) {
  // The devkit transforms the 8-bit PNG, so quantise before the lookup.
  cv::Mat bytes = quantise_probability(probability, what);
  evaluator.add(bev.to_bev(bytes, what), bev.to_bev(road, what + " (road)"),
                bev.to_bev(valid, what + " (valid)"), category, what + " (BEV)");
}

}  // namespace roadfuse::eval
