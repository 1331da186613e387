#include <catch2/catch.hpp>
#include <Eigen/Dense>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>

#include "data/calib.h"
#include "data/kitti.h"
#include "data/pointcloud.h"
#include "data/projection.h"
#include "data/synth.h"
#include "nn/atomic_file.h"
#include "nn/threads.h"

using namespace roadfuse::data;
namespace fs = std::filesystem;

namespace {

// A small, fast configuration: 414x125 (the training resolution) and a narrower LiDAR field.
SynthOptions small_options(int frames = 6, uint64_t seed = 7) {
  SynthOptions o;
  o.frames = frames;
  o.seed = seed;
  o.width = 414;
  o.height = 125;
  o.lidar_azimuth_fov_deg = 90.0;
  return o;
}

struct TempDir {
  fs::path path;
  explicit TempDir(const std::string& name)
      : path(fs::temp_directory_path() / ("roadfuse_test_synth_" + name + "_" + std::to_string(getpid()))) {
    fs::remove_all(path);
  }
  ~TempDir() { fs::remove_all(path); }
};

std::map<std::string, std::string> read_tree(const fs::path& root) {
  std::map<std::string, std::string> files;
  for (const auto& entry : fs::recursive_directory_iterator(root))
    if (entry.is_regular_file())
      files[fs::relative(entry.path(), root).string()] = roadfuse::nn::read_file(entry.path().string());
  return files;
}

// Velodyne point of the camera ray through pixel (x, y) at image-chain depth w.
Eigen::Vector3d back_project(const Calib& calib, int x, int y, double w) {
  const Matrix34d A = calib.velo_to_image();
  const Eigen::Matrix3d M = A.leftCols<3>();
  return M.inverse() * (Eigen::Vector3d(x + 0.5, y + 0.5, 1.0) * w - A.col(3));
}

// Height above the road plane of Tr_cam_to_road (the road frame's y points down).
double height_above_road_plane(const Calib& calib, const Eigen::Vector3d& p) {
  const Eigen::Vector4d rect = calib.velo_to_rect_cam() * Eigen::Vector4d(p.x(), p.y(), p.z(), 1.0);
  const Eigen::Vector3d road = calib.Tr_cam_to_road->leftCols<3>() * rect.head<3>() + calib.Tr_cam_to_road->col(3);
  return -road.y();
}

}  // namespace

TEST_CASE("data: synthetic frame ids follow KITTI's um/umm/uu proportions", "[data][synth]") {
  const auto ids = synthetic_frame_ids(289);
  REQUIRE(ids.size() == 289);
  std::map<std::string, int> per_category;
  for (const auto& id : ids) per_category[frame_category(id)]++;
  CHECK(per_category["um"] == 95);
  CHECK(per_category["umm"] == 96);
  CHECK(per_category["uu"] == 98);
  CHECK(ids.front() == "um_000000");
  CHECK(ids[95] == "umm_000000");
  CHECK(ids.back() == "uu_000097");
  CHECK(std::set<std::string>(ids.begin(), ids.end()).size() == ids.size());
  REQUIRE_THROWS_WITH(synthetic_frame_ids(-1), Catch::Contains("frames"));
  SynthOptions bad = small_options();
  REQUIRE_THROWS_WITH(render_synthetic_frame(bad, 6), Catch::Contains("frame index 6"));
  bad.width = 4;
  REQUIRE_THROWS_WITH(render_synthetic_frame(bad, 0), Catch::Contains("width"));
}

TEST_CASE("data: synthetic LiDAR points land on the surface the camera image shows", "[data][synth]") {
  const SynthOptions opt = small_options();
  TempDir dir("lidar");
  SynthOptions write_opt = opt;
  write_synthetic_dataset(dir.path.string(), write_opt);
  const KittiLayout layout(dir.path.string());
  for (int index : {0, 2, 4}) {  // one um, one umm, one uu frame
    const SynthFrame fr = render_synthetic_frame(opt, index);
    INFO("frame " << fr.id);
    // Through the files as the loader reads them.
    const Calib calib = read_calib(layout.calib_path(fr.id));
    const PointCloud cloud = read_velodyne_bin(layout.velodyne_path(fr.id));
    REQUIRE(cloud.xyzi == fr.cloud.xyzi);
    REQUIRE(cloud.size() > 20000);
    const ProjectedPoints pts = project_points(cloud, calib, opt.width, opt.height);
    REQUIRE(pts.size() > 3000);
    size_t same_surface = 0, same_depth = 0;
    for (size_t k = 0; k < pts.size(); ++k) {
      const int x = pts.pixel[k] % opt.width, y = pts.pixel[k] / opt.width;
      const int hit = fr.point_surface[pts.point_index[k]];
      if (fr.surface.at<uint8_t>(y, x) == hit) ++same_surface;
      const double w = calib.velo_to_image().row(2).dot(Eigen::Vector4d(
          cloud.x(pts.point_index[k]), cloud.y(pts.point_index[k]), cloud.z(pts.point_index[k]), 1.0));
      // A point lands anywhere inside its pixel, so its depth lies between the depths rendered
      // at the centres of the pixel and its 4-neighbours (plus the range noise).
      float lo = fr.depth.at<float>(y, x), hi = lo;
      for (auto [dx, dy] : {std::pair{1, 0}, {-1, 0}, {0, 1}, {0, -1}}) {
        const int xx = std::clamp(x + dx, 0, opt.width - 1), yy = std::clamp(y + dy, 0, opt.height - 1);
        if (fr.surface.at<uint8_t>(yy, xx) != hit) continue;
        lo = std::min(lo, fr.depth.at<float>(yy, xx));
        hi = std::max(hi, fr.depth.at<float>(yy, xx));
      }
      const double tol = 0.06 + 0.01 * w;
      if (w > lo - tol && w < hi + tol) ++same_depth;
    }
    const double surface_rate = double(same_surface) / pts.size();
    const double depth_rate = double(same_depth) / pts.size();
    INFO("same surface " << surface_rate << ", same depth " << depth_rate << " of " << pts.size());
    CHECK(surface_rate >= 0.95);
    CHECK(depth_rate >= 0.95);
    // Road returns lie on the calibrated road plane: ALT on the road is meaningful.
    int road_points = 0, on_plane = 0;
    for (size_t i = 0; i < cloud.size(); ++i) {
      if (!is_road_surface(fr.point_surface[i])) continue;
      ++road_points;
      const Eigen::Vector3d p(cloud.x(i), cloud.y(i), cloud.z(i));
      if (std::abs(height_above_road_plane(calib, p)) < 0.2) ++on_plane;
      CHECK(fr.road.contains(p.x(), p.y(), 0.1));
    }
    CHECK(road_points > 2000);
    CHECK(on_plane >= 0.99 * road_points);
  }
}

TEST_CASE("data: synthetic ground truth is the rendered road surface", "[data][synth]") {
  const SynthOptions opt = small_options();
  TempDir dir("gt");
  write_synthetic_dataset(dir.path.string(), opt);
  const KittiLayout layout(dir.path.string());
  for (int index = 0; index < opt.frames; ++index) {
    const SynthFrame fr = render_synthetic_frame(opt, index);
    INFO("frame " << fr.id);
    cv::Mat road, valid;
    read_road_gt(layout.gt_path(fr.id), road, valid);
    REQUIRE(road.size() == fr.surface.size());
    int road_pixels = 0, invalid = 0, mismatches = 0, band_violations = 0, off_footprint = 0;
    for (int y = 0; y < opt.height; ++y)
      for (int x = 0; x < opt.width; ++x) {
        const bool is_road = is_road_surface(fr.surface.at<uint8_t>(y, x));
        if (!valid.at<uint8_t>(y, x)) {
          ++invalid;
          // Invalid only next to a road/non-road change.
          bool change = false;
          for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
              const int yy = std::clamp(y + dy, 0, opt.height - 1), xx = std::clamp(x + dx, 0, opt.width - 1);
              change |= is_road_surface(fr.surface.at<uint8_t>(yy, xx)) != is_road;
            }
          band_violations += !change;
          continue;
        }
        const bool gt_road = road.at<uint8_t>(y, x) != 0;
        mismatches += gt_road != is_road;
        if (!gt_road) continue;
        ++road_pixels;
        // Independently of the surface ids: the 3-D point of a road pixel is inside the road's
        // footprint and on the road plane, not on a curb or sidewalk.
        const Eigen::Vector3d p = back_project(fr.calib, x, y, fr.depth.at<float>(y, x));
        const double h = height_above_road_plane(fr.calib, p);
        if (!fr.road.contains(p.x(), p.y(), 0.05) || std::abs(h) > 0.2) ++off_footprint;
      }
    const double n = double(opt.width) * opt.height;
    INFO("road " << road_pixels / n << " invalid " << invalid / n);
    CHECK(mismatches == 0);
    CHECK(band_violations == 0);
    CHECK(off_footprint == 0);
    CHECK(road_pixels > 0.08 * n);
    CHECK(road_pixels < 0.6 * n);
    CHECK(invalid > 0);
    CHECK(invalid < 0.05 * n);
    // Non-road pixels whose 3-D point is inside the road footprint are objects standing on it.
    int flat_non_road_in_footprint = 0;
    for (int y = 0; y < opt.height; ++y)
      for (int x = 0; x < opt.width; ++x) {
        if (!valid.at<uint8_t>(y, x) || road.at<uint8_t>(y, x)) continue;
        const float w = fr.depth.at<float>(y, x);
        if (w <= 0) continue;
        const Eigen::Vector3d p = back_project(fr.calib, x, y, w);
        if (fr.road.contains(p.x(), p.y(), -0.1) && height_above_road_plane(fr.calib, p) < 0.1)
          ++flat_non_road_in_footprint;
      }
    CHECK(flat_non_road_in_footprint == 0);
  }
}

TEST_CASE("data: synthetic files parse in the KITTI road format", "[data][synth]") {
  const SynthOptions opt = small_options();
  TempDir dir("format");
  write_synthetic_dataset(dir.path.string(), opt);
  const KittiLayout layout(dir.path.string());
  const auto ids = layout.frame_ids();
  REQUIRE(ids.size() == 6);
  std::set<std::string> categories;
  for (const auto& id : ids) {
    INFO(id);
    categories.insert(frame_category(id));
    // Calib text: every key with its KITTI value count.
    std::istringstream text(roadfuse::nn::read_file(layout.calib_path(id)));
    std::map<std::string, int> counts;
    std::string line;
    while (std::getline(text, line)) {
      std::istringstream fields(line);
      std::string key;
      fields >> key;
      REQUIRE(key.back() == ':');
      int n = 0;
      double v;
      while (fields >> v) ++n;
      counts[key.substr(0, key.size() - 1)] = n;
    }
    for (const char* key : {"P0", "P1", "P2", "P3", "Tr_velo_to_cam", "Tr_imu_to_velo", "Tr_cam_to_road"})
      CHECK(counts[key] == 12);
    CHECK(counts["R0_rect"] == 9);
    const Calib calib = read_calib(layout.calib_path(id));
    REQUIRE(calib.Tr_cam_to_road.has_value());
    CHECK(calib.P2(0, 0) == Approx(721.5377 / 3.0));
    CHECK(calib.Tr_velo_to_cam(1, 2) == Approx(-0.9998902));
    // Velodyne: float32 quadruples with KITTI-like intensities.
    CHECK(fs::file_size(layout.velodyne_path(id)) % 16 == 0);
    const PointCloud cloud = read_velodyne_bin(layout.velodyne_path(id));
    for (size_t i = 0; i < cloud.size(); ++i) {
      REQUIRE(cloud.intensity(i) >= 0.0f);
      REQUIRE(cloud.intensity(i) <= 1.0f);
    }
    // Images: the requested size; the ground truth only in KITTI's three colours.
    const cv::Mat image = read_image(layout.image_path(id));
    CHECK(image.cols == opt.width);
    CHECK(image.rows == opt.height);
    const cv::Mat gt = read_image(layout.gt_path(id));
    REQUIRE(gt.size() == image.size());
    std::set<std::tuple<int, int, int>> colours;
    for (int y = 0; y < gt.rows; ++y)
      for (int x = 0; x < gt.cols; ++x) {
        const cv::Vec3b c = gt.at<cv::Vec3b>(y, x);
        colours.insert({c[0], c[1], c[2]});
      }
    CHECK(colours == std::set<std::tuple<int, int, int>>{{255, 0, 255}, {0, 0, 255}, {0, 0, 0}});
  }
  CHECK(categories == std::set<std::string>{"um", "umm", "uu"});
  // Rewriting in place is fine; stray frames of an earlier, larger run are an error.
  write_synthetic_dataset(dir.path.string(), opt);
  REQUIRE_THROWS_WITH(write_synthetic_dataset(dir.path.string(), small_options(4)),
                      Catch::Contains("_000001") && Catch::Contains("empty folder"));
}

TEST_CASE("data: synthetic datasets are byte-identical per seed, whatever the threads", "[data][synth]") {
  const int saved_threads = roadfuse::nn::num_threads();
  TempDir a("seed_a"), b("seed_b"), c("seed_c");
  const SynthOptions opt = small_options(3, 11);
  roadfuse::nn::set_num_threads(1);
  write_synthetic_dataset(a.path.string(), opt);
  roadfuse::nn::set_num_threads(2);
  write_synthetic_dataset(b.path.string(), opt);
  write_synthetic_dataset(c.path.string(), small_options(3, 12));
  roadfuse::nn::set_num_threads(saved_threads);
  const auto files_a = read_tree(a.path), files_b = read_tree(b.path), files_c = read_tree(c.path);
  REQUIRE(files_a.size() == 12);
  CHECK(files_a == files_b);
  REQUIRE(files_c.size() == 12);
  for (const auto& [name, bytes] : files_a) {
    INFO(name);
    if (name.find("/calib/") != std::string::npos) CHECK(files_c.at(name) == bytes);  // the same KITTI calibration
    else CHECK(files_c.at(name) != bytes);
  }
}

TEST_CASE("data: synthetic scenes hold the content the thesis' cases need", "[data][synth]") {
  SynthOptions opt = small_options(30, 3);
  opt.width = 207;
  opt.height = 63;
  opt.lidar_azimuth_fov_deg = 60;
  opt.lidar_azimuth_step_deg = 0.36;
  std::map<int, int> surface_frames;  // surface id -> frames showing it
  int frames_with_road_shadow = 0, shadow_darker = 0;
  int frames_with_low_points = 0, marked_um = 0, marked_uu = 0, uu = 0, um = 0;
  for (int i = 0; i < opt.frames; ++i) {
    const SynthFrame fr = render_synthetic_frame(opt, i);
    std::set<int> seen;
    for (int y = 0; y < fr.surface.rows; ++y)
      for (int x = 0; x < fr.surface.cols; ++x) seen.insert(fr.surface.at<uint8_t>(y, x));
    for (int id : seen) surface_frames[id]++;
    // Hard cast shadows on the road, visibly darker than the sunlit road.
    double lit_sum = 0, shadow_sum = 0;
    int lit = 0, shadowed = 0;
    for (int y = 0; y < fr.surface.rows; ++y)
      for (int x = 0; x < fr.surface.cols; ++x) {
        if (fr.surface.at<uint8_t>(y, x) != kRoad) continue;
        const cv::Vec3b c = fr.rgb.at<cv::Vec3b>(y, x);
        const double grey = (c[0] + c[1] + c[2]) / 3.0;
        if (fr.shadow.at<uint8_t>(y, x)) shadow_sum += grey, ++shadowed;
        else lit_sum += grey, ++lit;
      }
    if (shadowed > 20 && lit > 20) {
      ++frames_with_road_shadow;
      shadow_darker += shadow_sum / shadowed < 0.85 * lit_sum / lit;
    }
    // The ALT outlier case: LiDAR returns metres below the road plane.
    int low = 0;
    for (size_t k = 0; k < fr.cloud.size(); ++k) {
      const Eigen::Vector3d p(fr.cloud.x(k), fr.cloud.y(k), fr.cloud.z(k));
      low += height_above_road_plane(fr.calib, p) < -1.2;
    }
    frames_with_low_points += low > 50;
    const bool marked = seen.count(kLaneMarking) > 0;
    if (fr.category == "uu") {
      ++uu;
      marked_uu += marked;
    } else {
      ++um;
      marked_um += marked;
    }
  }
  // Most frames have shadows on the road; overcast frames (about 1 in 8) have faint ones.
  CHECK(frames_with_road_shadow >= opt.frames / 2);
  CHECK(shadow_darker >= opt.frames / 2);
  CHECK(marked_uu == 0);
  CHECK(marked_um >= um - 2);
  CHECK(uu > 5);
  CHECK(frames_with_low_points >= 1);
  CHECK(frames_with_low_points <= opt.frames / 2);
  for (SurfaceId id : {kRoad, kCurb, kSidewalk, kGrass, kCar, kBuilding, kPole, kFoliage, kSky}) {
    INFO(surface_name(id));
    CHECK(surface_frames[id] >= 2);
  }
}
