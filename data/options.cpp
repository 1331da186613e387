#include "data/options.h"

#include <stdexcept>

#include "data/bev.h"
#include "data/modality.h"

namespace roadfuse::data {

namespace {

// data.view and data.bev.cell_m against the inputs and the network's size.
void check_view(const DataOptions& options) {
  if (options.view != "perspective" && options.view != "bev")
    throw std::runtime_error("data.view: expected \"perspective\" or \"bev\", got \"" + options.view + "\"");
  if (options.view == "perspective") {
    for (const auto& m : options.inputs)
      if (is_bev_modality(m))
        throw std::runtime_error("data.inputs: \"" + m + "\" is a map of the bird's-eye-view grid; it needs "
                                 "data.view \"bev\"");
    return;
  }
  const BevGrid grid = bev_grid(options.bev_cell_m);
  if (options.height != grid.rows() || options.width != grid.cols())
    throw std::runtime_error("data.height/data.width: " + std::to_string(options.height) + "x" +
                             std::to_string(options.width) + " but data.view \"bev\" with data.bev.cell_m " +
                             std::to_string(options.bev_cell_m) + " makes a grid of " + std::to_string(grid.rows()) +
                             " rows (z 6..46 m) x " + std::to_string(grid.cols()) +
                             " columns (x -10..10 m): set data.height " + std::to_string(grid.rows()) +
                             " and data.width " + std::to_string(grid.cols()));
  if (options.lidar.resolution != "image")
    throw std::runtime_error("data.lidar.resolution: \"" + options.lidar.resolution +
                             "\" makes the perspective maps on the network's grid, which in data.view \"bev\" "
                             "is the bird's-eye grid: use \"image\"");
}

}  // namespace

void check_data_options(const DataOptions& options) {
  check_inputs(options.inputs);
  if (options.height < 1 || options.width < 1)
    throw std::runtime_error("data.height/data.width: expected positive sizes, got " +
                             std::to_string(options.height) + "x" + std::to_string(options.width));
  check_view(options);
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
  lidar.view = options.view;
  lidar.bev_cell_m = options.bev_cell_m;
  if (lidar.resolution == "network") {
    lidar.grid_width = options.width;
    lidar.grid_height = options.height;
  }
  return lidar;
}

}  // namespace roadfuse::data
