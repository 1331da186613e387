// normalize_modality and load_frame (declared in data/lidar_images.h).
#include <chrono>
#include <stdexcept>

#include "data/bev.h"
#include "data/calib.h"
#include "data/kitti.h"
#include "data/lidar_images.h"
#include "data/modality.h"
#include "data/pointcloud.h"

namespace roadfuse::data {

cv::Mat normalize_modality(const std::string& name, const cv::Mat& raw, const LidarImageOptions& options) {
  if (const Modality* m = find_modality(name)) return m->normalize(raw, options);
  std::string names;
  for (const auto& known : modality_names()) names += (names.empty() ? "" : ", ") + known;
  throw std::runtime_error("normalize_modality: unknown modality '" + name + "': expected one of " + names);
}

namespace {

// The frame of a BEV model (LidarImageOptions::view "bev"): every image of the perspective frame
// through the devkit's lookup (unmapped cells are 0, so invalid), and the BEV grid's LiDAR maps.
Frame bev_frame(const Frame& perspective, const Calib& calib, const PointCloud& cloud,
                const LidarImageOptions& options, const std::string& calib_path) {
  const BevGrid grid = bev_grid(options.bev_cell_m);
  const BevTransform bev(calib, perspective.rgb.cols, perspective.rgb.rows, calib_path, grid);
  Frame out;
  out.id = perspective.id;
  out.category = perspective.category;
  out.lidar_warning = perspective.lidar_warning;
  const std::string what = perspective.id;
  out.rgb = bev.to_bev(perspective.rgb, what + " (image)");
  if (!perspective.road.empty()) {
    out.road = bev.to_bev(perspective.road, what + " (road)");
    out.valid = bev.to_bev(perspective.valid, what + " (valid)");
  }
  // The perspective maps are full-image size ("image" resolution: check_data_options).
  for (const auto& [name, map] : perspective.lidar) out.lidar[name] = bev.to_bev(map, what + " (" + name + ")");
  if (!perspective.lidar_valid.empty()) out.lidar_valid = bev.to_bev(perspective.lidar_valid, what + " (lidar valid)");
  const LidarBev grid_maps = make_lidar_bev(cloud, calib, grid, calib_path);
  for (const Modality& m : modalities())
    if (m.bev_grid) out.lidar[std::string(m.name)] = grid_maps.stacked();
  return out;
}

}  // namespace

Frame load_frame(const std::string& root, const std::string& split, const std::string& id,
                 const LidarImageOptions& options, const LoadOptions& load) {
  using clock = std::chrono::steady_clock;
  const auto t0 = clock::now();
  const KittiLayout layout(root, split);
  Frame frame;
  frame.id = id;
  frame.category = frame_category(id);
  const std::string image_path = layout.image_path(id);
  frame.rgb = read_image(image_path);
  if (load.ground_truth && layout.has_gt(id)) {
    const std::string gt_path = layout.gt_path(id);
    read_road_gt(gt_path, frame.road, frame.valid);
    if (frame.road.size() != frame.rgb.size())
      throw std::runtime_error(gt_path + ": ground truth is " + std::to_string(frame.road.cols) +
                               "x" + std::to_string(frame.road.rows) + " but the image " +
                               image_path + " is " + std::to_string(frame.rgb.cols) + "x" +
                               std::to_string(frame.rgb.rows));
  }
  const Calib calib = read_calib(layout.calib_path(id));
  const std::string cloud_path = layout.velodyne_path(id);
  const PointCloud cloud = read_point_cloud(cloud_path);
  if (load.maps.model_reads_intensity) check_intensity(cloud_path, cloud);
  const auto t1 = clock::now();
  LidarImages images = make_lidar_images(cloud, calib, frame.rgb.cols, frame.rgb.rows, options, load.maps);
  if (load.timing) {
    load.timing->read = std::chrono::duration<double>(t1 - t0).count();
    load.timing->lidar = std::chrono::duration<double>(clock::now() - t1).count();
  }
  frame.lidar_warning = warn_if_no_lidar_coverage(id, cloud_path, cloud, images);
  for (const Modality& m : modalities())
    if (m.lidar_map && !(images.*m.lidar_map).empty()) frame.lidar[std::string(m.name)] = images.*m.lidar_map;
  frame.lidar_valid = images.valid;
  if (options.view == "bev") return bev_frame(frame, calib, cloud, options, layout.calib_path(id));
  return frame;
}

}  // namespace roadfuse::data
