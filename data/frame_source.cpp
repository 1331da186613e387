// KITTI road layout frames as a FrameSource (data/frame_source.h).
#include <filesystem>
#include <stdexcept>
#include <system_error>

#include "data/frame_source.h"
#include "data/hash.h"
#include "data/kitti.h"
#include "data/lidar_images.h"
#include "data/modality.h"

namespace roadfuse::data {

FrameSource kitti_frame_source(const DataOptions& options) {
  return kitti_frame_source(options, options.root, "training");
}

FrameSource kitti_frame_source(const DataOptions& options, const std::string& root,
                               const std::string& split) {
  const LidarImageOptions lidar = lidar_image_options(options);
  const bool strict = options.strict && uses_lidar(options.inputs);
  // The maps of the inputs only (each map is made on its own, so they are the same), and the
  // intensity rules only for a model that reads it.
  LoadOptions load;
  load.maps = LidarMaps::for_inputs(options.inputs);
  load.target = options.target;
  const std::string target = options.target;
  FrameSource source;
  source.list_ids = [root, split, target] { return list_frames(root, split, target); };
  source.load = [root, split, lidar, strict, load](const std::string& id) {
    Frame frame = load_frame(root, split, id, lidar, load);
    if (strict && !frame.lidar_warning.empty())
      throw std::runtime_error(frame.lidar_warning + " (an error with --strict)");
    return frame;
  };
  source.normalize = [lidar](const std::string& modality, const cv::Mat& raw) {
    return normalize_modality(modality, raw, lidar);
  };
  source.fingerprint = [root, split, target] {
    const KittiLayout layout(root, split, target);
    uint64_t h = fnv1a64(split);
    for (const std::string& id : layout.frame_ids()) {
      h = fnv1a64(id, h);
      for (const std::string& path : {layout.image_path(id), layout.gt_path(id),
                                      layout.calib_path(id), layout.velodyne_path(id)}) {
        std::error_code size_error, time_error;
        const auto size = std::filesystem::file_size(path, size_error);
        const auto time = std::filesystem::last_write_time(path, time_error);
        // A missing file stamps as missing; loading it later reports it by name.
        const std::string stamp =
            size_error || time_error
                ? std::string("-")
                : std::to_string(size) + ":" + std::to_string(time.time_since_epoch().count());
        h = fnv1a64(stamp + ";", h);
      }
    }
    return hex64(h);
  };
  return source;
}

}  // namespace roadfuse::data
