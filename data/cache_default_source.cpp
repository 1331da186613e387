// The default FrameSource of the cache: KITTI road layout frames from data.root/training.
#include "data/cache.h"
#include "data/config_fields.h"
#include "data/kitti.h"
#include "data/lidar_images.h"

namespace roadfuse::data {

FrameSource kitti_frame_source(const nlohmann::json& data_config) {
  return kitti_frame_source(data_config, config_fields::get_string(data_config, "root"), "training");
}

FrameSource kitti_frame_source(const nlohmann::json& data_config, const std::string& root,
                               const std::string& split) {
  LidarImageOptions lidar;
  lidar.adi_radius = config_fields::get_int(data_config, "lidar.adi_radius");
  lidar.alt_clip_percentile = config_fields::get_number(data_config, "lidar.alt_clip_percentile");
  FrameSource source;
  source.list_ids = [root, split] { return list_frames(root, split); };
  source.load = [root, split, lidar](const std::string& id) {
    return load_frame(root, split, id, lidar);
  };
  source.normalize = [](const std::string& modality, const cv::Mat& raw) {
    return normalize_modality(modality, raw);
  };
  return source;
}

CacheView prepare(const nlohmann::json& data_config, bool* built) {
  return prepare(data_config, kitti_frame_source(data_config), built);
}

}  // namespace roadfuse::data
