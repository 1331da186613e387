#include "data/options.h"

#include <stdexcept>

#include "data/kitti.h"
#include "data/modality.h"

namespace roadfuse::data {

void check_data_options(const DataOptions& options) {
  check_inputs(options.inputs);
  check_target(options.target);
  if (options.height < 1 || options.width < 1)
    throw std::runtime_error("data.height/data.width: expected positive sizes, got " +
                             std::to_string(options.height) + "x" + std::to_string(options.width));
  const SplitOptions& split = options.split;
  // With data.max_frames the dataset has at most that many frames: the test set's rule
  // (data/splits.h test_frame_count) on that count, as make_splits applies it on the frames.
  if (split.max_frames > 0 && split.test_frames >= 0 && (split.folds == 0 || split.folds >= 2)) {
    try {
      test_frame_count(split, split.max_frames);
    } catch (const std::runtime_error& e) {
      throw std::runtime_error(std::string(e.what()) + " (data.max_frames = " + std::to_string(split.max_frames) + ")");
    }
  }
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
