#pragma once
// A frame: one camera image with its LiDAR maps and road ground truth, aligned pixel for pixel.
// This is the currency between the KITTI/synthetic readers, the LiDAR image builders,
// augmentation and the training cache.
#include <opencv2/core.hpp>

#include <map>
#include <string>

namespace roadfuse::data {

struct Frame {
  std::string id;        // "um_000000" (the category is part of the id)
  std::string category;  // "um", "umm" or "uu"
  cv::Mat rgb;           // CV_8UC3, BGR channel order as OpenCV reads PNGs
  cv::Mat road;          // CV_8U: 1 road, 0 not road (empty when there is no ground truth)
  cv::Mat valid;         // CV_8U: 1 where the ground truth is valid (KITTI's red > 0)
  // Dense LiDAR maps in raw units, CV_32F: "alt" (m, velodyne z), "adi" (m per pixel),
  // "depth" (m, camera z), "intensity" ([0, 1]).
  std::map<std::string, cv::Mat> lidar;
  cv::Mat lidar_valid;   // CV_8U: 1 inside the convex hull of the projected points
  // Why the LiDAR maps are all zero (no point, or fewer than 3 projected into the image); empty
  // when the frame has LiDAR coverage. Set by load_frame (data/lidar_images.h).
  std::string lidar_warning;
};

}  // namespace roadfuse::data
