#pragma once
// Where frames come from: the cache builds its samples from a FrameSource, and applying a model
// to new frames (train/apply/predict.h) reads them through one.
#include <opencv2/core.hpp>

#include <functional>
#include <string>
#include <vector>

#include "data/frame.h"
#include "data/options.h"

namespace roadfuse::data {

// Where frames come from. The default (kitti_frame_source) lists and loads ROOT/training with
// data/kitti.h and data/lidar_images.h; tests pass hand-made frames.
struct FrameSource {
  std::function<std::vector<std::string>()> list_ids;
  std::function<Frame(const std::string& id)> load;  // full resolution, raw units, with road/valid
  // Raw modality -> network range, CV_32F ("rgb": CV_8UC3 BGR -> CV_32FC3 RGB).
  std::function<cv::Mat(const std::string& modality, const cv::Mat& raw)> normalize;
  // Optional: a stamp of the files behind the frames (kitti_frame_source: every frame's file
  // sizes and modification times, hashed). A cache whose stored stamp differs is rebuilt, so a
  // dataset regenerated or edited in place never trains from stale samples.
  std::function<std::string()> fingerprint;
};

// ROOT/training of data.root, lidar options from data.lidar, normalize_modality.
FrameSource kitti_frame_source(const DataOptions& options);
// The same frames read from another KITTI layout folder and split ("training" or "testing"),
// with the LiDAR options of `options` (for applying a model to new frames).
FrameSource kitti_frame_source(const DataOptions& options, const std::string& root,
                               const std::string& split);

}  // namespace roadfuse::data
