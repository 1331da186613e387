#pragma once
// Writes one frame's LiDAR images for inspection (`roadfuse lidar-images`): raw-unit .npy files
// that np.load reads, coloured PNG previews and the projected points over the RGB image.
#include <string>
#include <vector>

#include "data/lidar_images.h"

namespace roadfuse::data {

struct LidarExportResult {
  std::vector<std::string> files;  // every file written, in order
  size_t in_image_points = 0;      // before z-buffering
  size_t kept_points = 0;          // after z-buffering
  int width = 0, height = 0;
};

// Reads ROOT/<split>/{image_2,calib,velodyne} for `id` (no ground truth needed) and writes into
// out_dir (created if missing), each file atomically:
//   <id>_alt.npy, <id>_adi.npy, <id>_depth.npy, <id>_intensity.npy   float32 HxW, raw units
//   <id>_sparse_alt.npy   float32, NaN where no point landed
//   <id>_valid.npy        uint8, 1 inside the convex hull of the projected points
//   <id>_{alt,adi,depth,intensity}.png   colour previews of normalize_modality with `options`
//                         (the ADI on options.adi_scale, as the network reads it; black outside
//                         the hull), a colour bar in raw units below
//   <id>_overlay.png      the kept points drawn on the image, coloured by depth (near = red)
// A frame without LiDAR coverage is written with a warning, or refused (nothing written) when
// `strict`.
LidarExportResult export_lidar_images(const std::string& kitti_root, const std::string& split,
                                      const std::string& id, const std::string& out_dir,
                                      const LidarImageOptions& options = {}, bool strict = false);

}  // namespace roadfuse::data
