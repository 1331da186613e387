#pragma once
// The data section of a run config (data.*) as plain values. train/core/config.h parses and validates
// the JSON once and fills this; the defaults here are the schema's defaults (docs/CONFIG.md).
#include <string>
#include <vector>

#include "data/augment.h"
#include "data/lidar_images.h"
#include "data/splits.h"

namespace roadfuse::data {

struct DataOptions {
  std::string root = "datasets/synth";      // KITTI road layout folder holding training/
  std::vector<std::string> inputs = {"rgb"};  // rows of data/modality.h, in channel order
  int height = 125, width = 414;            // training resolution
  std::string cache_dir = "cache";
  SplitOptions split;                       // data.seed, test_frames, folds, val_fraction, max_frames
  AugmentOptions augment;                   // data.augment.*
  LidarImageOptions lidar;                  // data.lidar.*
  // data.view: "perspective" (the camera's image plane) or "bev" (the devkit's bird's-eye grid,
  // data/bev.h, with cells of data.bev.cell_m metres; data.height x data.width must be that grid).
  std::string view = "perspective";
  double bev_cell_m = 0.05;                 // data.bev.cell_m
  // `--strict` on the command line (no config key, not part of the cache key): when the inputs
  // use a LiDAR modality, a frame without LiDAR coverage is an error instead of a warning.
  bool strict = false;
};

// The rules of the data section that span keys or need the modality table: inputs (check_inputs),
// positive sizes, and test_frames + folds fitting in max_frames. Errors start with the key
// ("data.inputs: ...").
void check_data_options(const DataOptions& options);

// options.lidar as make_lidar_images needs it: with data.lidar.resolution "network", the grid is
// the network's, data.width x data.height. Every loader of a run's frames goes through this.
LidarImageOptions lidar_image_options(const DataOptions& options);

}  // namespace roadfuse::data
