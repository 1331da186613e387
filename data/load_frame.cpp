// normalize_modality and load_frame (declared in data/lidar_images.h).
#include <opencv2/imgproc.hpp>

#include <stdexcept>

#include "data/calib.h"
#include "data/kitti.h"
#include "data/lidar_images.h"
#include "data/pointcloud.h"

namespace roadfuse::data {

namespace {

cv::Mat require_single_float(const std::string& modality, const cv::Mat& raw) {
  if (raw.type() != CV_32F)
    throw std::runtime_error("normalize_modality '" + modality +
                             "': expected a CV_32F map, got OpenCV type " + std::to_string(raw.type()));
  return raw;
}

}  // namespace

cv::Mat normalize_modality(const std::string& modality, const cv::Mat& raw) {
  cv::Mat out;
  if (modality == "rgb") {
    if (raw.type() != CV_8UC3)
      throw std::runtime_error("normalize_modality 'rgb': expected CV_8UC3 BGR, got OpenCV type " +
                               std::to_string(raw.type()));
    cv::Mat rgb;
    cv::cvtColor(raw, rgb, cv::COLOR_BGR2RGB);
    rgb.convertTo(out, CV_32FC3, 1.0 / 255.0);
  } else if (modality == "alt") {
    require_single_float(modality, raw).convertTo(out, CV_32F, 1.0 / 6.0, 3.0 / 6.0);
  } else if (modality == "adi") {
    require_single_float(modality, raw).convertTo(out, CV_32F, 1.0 / 0.2);
    cv::min(out, 1.0, out);
  } else if (modality == "depth") {
    require_single_float(modality, raw).convertTo(out, CV_32F, 1.0 / 80.0);
  } else if (modality == "intensity") {
    out = require_single_float(modality, raw).clone();
  } else {
    throw std::runtime_error("normalize_modality: unknown modality '" + modality +
                             "': expected rgb, alt, adi, depth or intensity");
  }
  return out;
}

Frame load_frame(const std::string& root, const std::string& split, const std::string& id,
                 const LidarImageOptions& options) {
  const KittiLayout layout(root, split);
  Frame frame;
  frame.id = id;
  frame.category = frame_category(id);
  const std::string image_path = layout.image_path(id);
  frame.rgb = read_image(image_path);
  if (layout.has_gt(id)) {
    const std::string gt_path = layout.gt_path(id);
    read_road_gt(gt_path, frame.road, frame.valid);
    if (frame.road.size() != frame.rgb.size())
      throw std::runtime_error(gt_path + ": ground truth is " + std::to_string(frame.road.cols) +
                               "x" + std::to_string(frame.road.rows) + " but the image " +
                               image_path + " is " + std::to_string(frame.rgb.cols) + "x" +
                               std::to_string(frame.rgb.rows));
  }
  const Calib calib = read_calib(layout.calib_path(id));
  const PointCloud cloud = read_point_cloud(layout.velodyne_path(id));
  LidarImages images = make_lidar_images(cloud, calib, frame.rgb.cols, frame.rgb.rows, options);
  frame.lidar["alt"] = images.alt;
  frame.lidar["adi"] = images.adi;
  frame.lidar["depth"] = images.depth;
  frame.lidar["intensity"] = images.intensity;
  frame.lidar_valid = images.valid;
  return frame;
}

}  // namespace roadfuse::data
