#include "data/options.h"

#include <stdexcept>

#include "data/modality.h"

namespace roadfuse::data {

void check_data_options(const DataOptions& options) {
  check_inputs(options.inputs);
  if (options.height < 1 || options.width < 1)
    throw std::runtime_error("data.height/data.width: expected positive sizes, got " +
                             std::to_string(options.height) + "x" + std::to_string(options.width));
  const SplitOptions& split = options.split;
  if (split.test_frames > 0 && split.max_frames > 0 && split.test_frames + split.folds > split.max_frames)
    throw std::runtime_error("data.test_frames: " + std::to_string(split.test_frames) +
                             " test frames and " + std::to_string(split.folds) +
                             " folds do not fit in data.max_frames = " + std::to_string(split.max_frames));
}

LidarImageOptions lidar_image_options(const DataOptions& options) {
  LidarImageOptions lidar = options.lidar;
  if (lidar.resolution == "network") {
    lidar.grid_width = options.width;
    lidar.grid_height = options.height;
  }
  return lidar;
}

}  // namespace roadfuse::data
