#include <catch2/catch.hpp>
#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "data/calib.h"
#include "data/kitti.h"
#include "data/pointcloud.h"
#include "data/projection.h"
#include "data/synth.h"
#include "nn/atomic_file.h"
#include "nn/threads.h"
#include "tests/test_helpers.h"

using namespace roadfuse::data;
using roadfuse::test::ScratchDir;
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
  ScratchDir dir("synth_lidar");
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
    REQUIRE(cloud.size() > 12000);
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
    // Road returns lie on the frame's road plane (the calibrated one, pitched and rolled by the
    // slopes element): ALT on the road is meaningful.
    int road_points = 0, on_plane = 0;
    for (size_t i = 0; i < cloud.size(); ++i) {
      if (!is_road_surface(fr.point_surface[i])) continue;
      ++road_points;
      const Eigen::Vector3d p(cloud.x(i), cloud.y(i), cloud.z(i));
      if (std::abs(fr.road.height_above_plane(p.x(), p.y(), p.z())) < 0.2) ++on_plane;
      CHECK(fr.road.contains(p.x(), p.y(), 0.1));
    }
    CHECK(road_points > 1500);
    CHECK(on_plane >= 0.99 * road_points);
  }
}

TEST_CASE("data: synthetic ground truth is the rendered road surface", "[data][synth]") {
  const SynthOptions opt = small_options();
  ScratchDir dir("synth_gt");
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
        const double h = fr.road.height_above_plane(p.x(), p.y(), p.z());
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
    // Non-road pixels whose 3-D point is inside the road footprint are objects standing on it:
    // at least 10 cm above the road seen just below them in the image.
    int flat_non_road_in_footprint = 0;
    auto height_at = [&](int x, int y) {
      const Eigen::Vector3d p = back_project(fr.calib, x, y, fr.depth.at<float>(y, x));
      return fr.road.height_above_plane(p.x(), p.y(), p.z());
    };
    for (int y = 0; y < opt.height; ++y)
      for (int x = 0; x < opt.width; ++x) {
        if (!valid.at<uint8_t>(y, x) || road.at<uint8_t>(y, x)) continue;
        const float w = fr.depth.at<float>(y, x);
        if (w <= 0) continue;
        const Eigen::Vector3d p = back_project(fr.calib, x, y, w);
        if (!fr.road.contains(p.x(), p.y(), -0.1)) continue;
        int below = y + 1;
        while (below < opt.height && below < y + 20 && !is_road_surface(fr.surface.at<uint8_t>(below, x))) ++below;
        if (below == opt.height || below == y + 20) continue;  // no road below: an object's top
        if (height_at(x, y) - height_at(x, below) < 0.1) ++flat_non_road_in_footprint;
      }
    CHECK(flat_non_road_in_footprint == 0);
  }
}

TEST_CASE("data: synthetic files parse in the KITTI road format", "[data][synth]") {
  const SynthOptions opt = small_options();
  ScratchDir dir("synth_format");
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
  ScratchDir a("synth_seed_a"), b("synth_seed_b"), c("synth_seed_c");
  const SynthOptions opt = small_options(3, 11);
  roadfuse::nn::set_num_threads(1);
  write_synthetic_dataset(a.path.string(), opt);
  roadfuse::nn::set_num_threads(2);
  write_synthetic_dataset(b.path.string(), opt);
  write_synthetic_dataset(c.path.string(), small_options(3, 12));
  roadfuse::nn::set_num_threads(saved_threads);
  const auto files_a = read_tree(a.path), files_b = read_tree(b.path), files_c = read_tree(c.path);
  // 3 frames (um, umm, uu) x image, road GT, calib, scan, plus the um frame's ego-lane GT.
  REQUIRE(files_a.size() == 13);
  CHECK(files_a == files_b);
  REQUIRE(files_c.size() == 13);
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
      low += fr.road.height_above_plane(p.x(), p.y(), p.z()) < -1.2;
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

namespace {

// LiDAR statistics of a scan as the camera sees it, for comparing a synthetic scan with the real
// one of tests/data/kitti: the points inside the 1242x375 image (before z-buffering), their share
// per group of 8 beams (beam index from the elevation angle, nearest of the HDL-64E's nominal
// elevations: group 0 is the 8 highest beams) and their median range.
struct ScanStats {
  size_t in_image = 0;
  double group_share[8] = {0};
  double median_range = 0;
};

ScanStats scan_stats(const PointCloud& cloud, const Calib& calib) {
  double elevations[64];
  for (int b = 0; b < 32; ++b) elevations[b] = 2.0 - b * (10.33 / 31.0);
  for (int b = 0; b < 32; ++b) elevations[32 + b] = -8.83 - b * ((24.8 - 8.83) / 31.0);
  const Matrix34d A = calib.velo_to_image();
  ScanStats st;
  std::vector<double> ranges;
  int groups[8] = {0};
  for (size_t i = 0; i < cloud.size(); ++i) {
    const Eigen::Vector3d img = A * Eigen::Vector4d(cloud.x(i), cloud.y(i), cloud.z(i), 1.0);
    if (img.z() < kMinCameraDepth) continue;
    const double u = img.x() / img.z(), v = img.y() / img.z();
    if (u < 0 || v < 0 || u >= 1242 || v >= 375) continue;
    const double horizontal = std::hypot(cloud.x(i), cloud.y(i));
    ranges.push_back(std::hypot(horizontal, double(cloud.z(i))));
    const double el = std::atan2(double(cloud.z(i)), horizontal) * 180 / M_PI;
    int beam = 0;
    for (int b = 1; b < 64; ++b)
      if (std::abs(el - elevations[b]) < std::abs(el - elevations[beam])) beam = b;
    groups[beam / 8]++;
  }
  st.in_image = ranges.size();
  if (ranges.empty()) return st;
  std::sort(ranges.begin(), ranges.end());
  st.median_range = ranges[ranges.size() / 2];
  for (int g = 0; g < 8; ++g) st.group_share[g] = double(groups[g]) / ranges.size();
  return st;
}

bool same_frame(const SynthFrame& a, const SynthFrame& b) {
  auto same_mat = [](const cv::Mat& x, const cv::Mat& y) {
    return x.size() == y.size() && x.type() == y.type() && cv::countNonZero(x.reshape(1) != y.reshape(1)) == 0;
  };
  return same_mat(a.rgb, b.rgb) && same_mat(a.gt, b.gt) && a.cloud.xyzi == b.cloud.xyzi;
}

SynthOptions tiny_options(int frames, uint64_t seed) {
  SynthOptions o = small_options(frames, seed);
  o.width = 207;
  o.height = 63;
  o.lidar_azimuth_step_deg = 0.36;
  return o;
}

}  // namespace

TEST_CASE("data: synthetic LiDAR scans match the real KITTI scan's statistics", "[data][synth][lidar]") {
  const std::string kitti = std::string(ROADFUSE_TEST_DATA) + "/kitti/training/";
  const Calib calib = read_calib(kitti + "calib/um_000000.txt");
  const ScanStats real = scan_stats(read_velodyne_bin(kitti + "velodyne/um_000000.bin"), calib);
  // The real scan, for reference: 18932 points in the image, median range 12.7 m.
  REQUIRE(real.in_image > 15000);
  // Default LiDAR, small images (the scan does not depend on the image size); two frames of each
  // category, projected through the full-size calibration the real scan is measured with.
  SynthOptions opt;
  opt.frames = 60;
  opt.width = 207;
  opt.height = 63;
  const Calib full = kitti_um000000_calib();
  double in_image = 0, median = 0, share[8] = {0};
  const int indices[] = {0, 10, 21, 31, 42, 52};
  for (int index : indices) {
    const SynthFrame fr = render_synthetic_frame(opt, index);
    const ScanStats st = scan_stats(fr.cloud, full);
    INFO(fr.id << ": " << st.in_image << " points in the image, median range " << st.median_range);
    // Each frame: within a factor 2 of the real scan's point count, median range 8-25 m.
    CHECK(st.in_image > 0.5 * real.in_image);
    CHECK(st.in_image < 2.0 * real.in_image);
    CHECK(st.median_range > 8.0);
    CHECK(st.median_range < 25.0);
    in_image += st.in_image / 6.0;
    median += st.median_range / 6.0;
    for (int g = 0; g < 8; ++g) share[g] += st.group_share[g] / 6.0;
  }
  INFO("mean " << in_image << " points in the image (real " << real.in_image << "), median range " << median
               << " m (real " << real.median_range << ")");
  CHECK(in_image > 0.7 * real.in_image);
  CHECK(in_image < 1.4 * real.in_image);
  CHECK(median > 0.8 * real.median_range);
  CHECK(median < 1.35 * real.median_range);
  for (int g = 0; g < 8; ++g) {
    INFO("beams " << 8 * g << "-" << 8 * g + 7 << ": share " << share[g] << ", real " << real.group_share[g]);
    CHECK(std::abs(share[g] - real.group_share[g]) < 0.07);
  }
}

TEST_CASE("data: every synthetic realism element can be switched off and changes the output", "[data][synth]") {
  SynthRealism none;
  disable_synth_elements(none, {"all"});
  for (const SynthElement& e : synth_elements()) CHECK_FALSE(none.*e.flag);
  SynthRealism one;
  disable_synth_elements(one, {"wet_patches", "people"});
  CHECK_FALSE(one.wet_patches);
  CHECK_FALSE(one.people);
  CHECK(one.cast_shadows);
  REQUIRE_THROWS_WITH(disable_synth_elements(one, {"shadows"}),
                      Catch::Contains("unknown element \"shadows\"") && Catch::Contains("cast_shadows"));
  // Each element, switched off alone, changes some of the first 12 frames (the blind zone only
  // shows in a full sweep) and leaves the output deterministic.
  SynthOptions opt = tiny_options(12, 5);
  opt.lidar_azimuth_fov_deg = 360;
  opt.lidar_azimuth_step_deg = 0.72;
  std::vector<SynthFrame> reference;
  for (int i = 0; i < opt.frames; ++i) reference.push_back(render_synthetic_frame(opt, i));
  CHECK(same_frame(reference[3], render_synthetic_frame(opt, 3)));
  for (const SynthElement& e : synth_elements()) {
    INFO(e.name);
    SynthOptions off = opt;
    disable_synth_elements(off.realism, {e.name});
    int changed = 0;
    for (int i = 0; i < opt.frames && changed == 0; ++i) changed += !same_frame(reference[i], render_synthetic_frame(off, i));
    CHECK(changed > 0);
  }
}

TEST_CASE("data: synthetic elements do what they say", "[data][synth]") {
  SynthOptions on = tiny_options(24, 9);
  const int n = on.frames;
  auto without = [&](std::vector<std::string> names) {
    SynthOptions o = on;
    disable_synth_elements(o.realism, names);
    return o;
  };
  const Calib calib = kitti_um000000_calib(on.width, on.height);
  // Counts over all frames of an options set. "Level" non-road ground: a grass, gravel, parking,
  // driveway or sidewalk return within 1.5 m of road returns and within 2.5 cm of their mean
  // height, where LiDAR geometry cannot tell road from not-road.
  struct Counts {
    long far_road = 0, near_road = 0, level_non_road = 0, ground_non_road = 0;
    long glass = 0, points = 0, shadow = 0, marking = 0, person = 0, side_road_frames = 0;
    double max_pitch = 0;
  };
  auto count = [&](const SynthOptions& o) {
    Counts c;
    for (int i = 0; i < n; ++i) {
      const SynthFrame fr = render_synthetic_frame(o, i);
      for (size_t k = 0; k < fr.cloud.size(); ++k) {
        const int id = fr.point_surface[k];
        const Eigen::Vector3d p(fr.cloud.x(k), fr.cloud.y(k), fr.cloud.z(k));
        ++c.points;
        if (is_road_surface(id)) (p.head<2>().norm() > 30 ? c.far_road : c.near_road)++;
        if (id == kCar && fr.road.height_above_plane(p.x(), p.y(), p.z()) > 1.15) ++c.glass;  // roughly the cabin
      }
      // Road returns within 30 m binned in 1 m cells: sum of z and count.
      std::map<std::pair<int, int>, std::pair<double, int>> road_cells;
      auto cell_of = [](double v) { return static_cast<int>(std::floor(v)); };
      for (size_t k = 0; k < fr.cloud.size(); ++k)
        if (is_road_surface(fr.point_surface[k]) && fr.cloud.x(k) < 30) {
          auto& cell = road_cells[{cell_of(fr.cloud.x(k)), cell_of(fr.cloud.y(k))}];
          cell.first += fr.cloud.z(k);
          cell.second += 1;
        }
      for (size_t k = 0; k < fr.cloud.size(); ++k) {
        const int id = fr.point_surface[k];
        if (!(id == kGrass || id == kGravel || id == kParking || id == kDriveway || id == kSidewalk) || fr.cloud.x(k) > 29)
          continue;
        double best = 1e9, road_z = 0;
        for (int dx = -1; dx <= 1; ++dx)
          for (int dy = -1; dy <= 1; ++dy) {
            const auto it = road_cells.find({cell_of(fr.cloud.x(k)) + dx, cell_of(fr.cloud.y(k)) + dy});
            if (it == road_cells.end()) continue;
            const double d = std::abs(dx) + std::abs(dy);
            if (d < best) best = d, road_z = it->second.first / it->second.second;
          }
        if (best > 100) continue;
        ++c.ground_non_road;
        c.level_non_road += std::abs(fr.cloud.z(k) - road_z) < 0.025;
      }
      c.shadow += cv::countNonZero(fr.shadow);
      c.marking += cv::countNonZero(fr.surface == kLaneMarking);
      c.person += cv::countNonZero(fr.surface == kPerson);
      c.side_road_frames += !fr.road.side_roads.empty();
      // The frame's road plane against the calibrated one, 40 m ahead.
      const double calib_z = [&] {
        const Eigen::Vector3d a(40, 0, fr.road.plane_z0 + fr.road.plane_zx * 40);
        return height_above_road_plane(calib, a);
      }();
      c.max_pitch = std::max(c.max_pitch, std::abs(calib_z));
    }
    return c;
  };
  const Counts all = count(on);
  {
    // Return loss thins the road beyond 30 m much more than near it.
    const Counts c = count(without({"lidar_return_loss"}));
    INFO("far road " << all.far_road << " of " << all.near_road << " near; without loss " << c.far_road << " of " << c.near_road);
    CHECK(all.far_road < 0.7 * c.far_road);
    CHECK(all.near_road > 0.8 * c.near_road);
    CHECK(all.glass < c.glass);
    CHECK(all.points < c.points);
  }
  {
    // Flush verges, driveways and bays put non-road ground at the road's height.
    const Counts c = count(without({"flush_verges", "driveways", "parking_bays"}));
    const double share_on = double(all.level_non_road) / all.ground_non_road;
    const double share_off = double(c.level_non_road) / c.ground_non_road;
    INFO("level non-road ground: " << share_on << " with, " << share_off << " without");
    CHECK(share_on > 1.5 * share_off);
    CHECK(share_on > 0.2);
  }
  {
    const Counts c = count(without({"slopes", "cast_shadows", "lane_markings", "people", "side_roads"}));
    INFO("road plane 40 m ahead up to " << all.max_pitch << " m off the calibrated one; without slopes " << c.max_pitch);
    CHECK(all.max_pitch > 0.5);
    CHECK(c.max_pitch < 0.01);
    CHECK(all.shadow > 0);
    CHECK(c.shadow == 0);
    CHECK(all.marking > 0);
    CHECK(c.marking == 0);
    CHECK(all.person > 0);
    CHECK(c.person == 0);
    CHECK(all.side_road_frames >= 3);
    CHECK(c.side_road_frames == 0);
  }
}

TEST_CASE("data: synthetic ego-lane ground truth is the right lane of the um scenes", "[data][synth][lane]") {
  const SynthOptions opt = small_options(30, 11);  // 10 um, 10 umm, 10 uu frames
  ScratchDir dir("synth_lane");
  write_synthetic_dataset(dir.path.string(), opt);
  const KittiLayout lanes(dir.path.string(), "training", "lane");
  REQUIRE(lanes.frame_ids().size() == 10);
  int um_frames = 0;
  for (int index = 0; index < opt.frames; ++index) {
    const SynthFrame fr = render_synthetic_frame(opt, index);
    INFO("frame " << fr.id);
    const std::string lane_file = (dir.path / "training/gt_image_2" / (lane_result_name(fr.id) + ".png")).string();
    if (fr.category != "um") {
      // KITTI has no ego-lane ground truth for umm and uu.
      CHECK(fr.lane_gt.empty());
      CHECK_FALSE(fs::exists(lane_file));
      continue;
    }
    ++um_frames;
    REQUIRE(fs::exists(lane_file));
    cv::Mat lane, lane_valid, road, valid;
    read_road_gt(lane_file, lane, lane_valid, "ego-lane ground truth");
    read_road_gt(KittiLayout(dir.path.string()).gt_path(fr.id), road, valid);
    // The file is the frame's lane_gt, and its don't-care band is the road GT's (as on KITTI).
    cv::Mat bgr[3];
    cv::split(fr.lane_gt, bgr);
    CHECK(cv::countNonZero((bgr[0] > 0) != (lane > 0)) == 0);
    CHECK(cv::countNonZero(lane_valid != valid) == 0);
    const Eigen::Matrix<double, 3, 4> A = fr.calib.velo_to_image();
    const Eigen::Matrix3d M_inv = A.leftCols<3>().inverse();
    const auto ground = [&](int u, int v) {
      const double d = fr.depth.at<float>(v, u);
      return Eigen::Vector3d(M_inv * (Eigen::Vector3d(d * (u + 0.5), d * (v + 0.5), d) - A.col(3)));
    };
    const SynthRoadGeometry& g = fr.road;
    int lane_pixels = 0, outside_road = 0, on_marking = 0, left_of_centre = 0, core_missed = 0, core = 0;
    int other_lane_marked = 0;
    for (int v = 0; v < opt.height; ++v)
      for (int u = 0; u < opt.width; ++u) {
        const bool is_lane = lane.at<uint8_t>(v, u) != 0;
        const uint8_t surface = fr.surface.at<uint8_t>(v, u);
        if (is_lane) {
          ++lane_pixels;
          outside_road += road.at<uint8_t>(v, u) == 0;
          on_marking += surface == kLaneMarking;
        }
        if (!valid.at<uint8_t>(v, u) || !road.at<uint8_t>(v, u)) continue;
        const Eigen::Vector3d p = ground(u, v);
        const double s = p.y() - (g.c0 + g.c1 * p.x() + g.c2 * p.x() * p.x());
        if (is_lane && (s >= 0 || s < -g.half_width)) ++left_of_centre;
        // The core of the right lane (clear of the centre line and the edge line) is lane; the
        // left lane is not.
        if (surface == kRoad && s > -g.half_width + 0.5 && s < -0.2) {
          ++core;
          core_missed += !is_lane;
        }
        if (s > 0.1) other_lane_marked += is_lane;
      }
    CHECK(lane_pixels > 0);
    CHECK(outside_road == 0);       // the lane lies inside the road
    CHECK(on_marking == 0);         // bounded by the markings, which are not part of it
    CHECK(left_of_centre == 0);     // between the centre line and the right road edge
    CHECK(other_lane_marked == 0);
    CHECK(core > 0);
    CHECK(core_missed == 0);
    CHECK(lane_pixels < cv::countNonZero(road));  // the road holds the other lane too
    // The car drives in it: the valid road pixels at the bottom centre of the image are lane.
    int bottom = 0, bottom_lane = 0;
    for (int v = opt.height - opt.height / 10; v < opt.height; ++v)
      for (int u = opt.width / 2 - 3; u <= opt.width / 2 + 3; ++u)
        if (valid.at<uint8_t>(v, u) && road.at<uint8_t>(v, u)) {
          ++bottom;
          bottom_lane += lane.at<uint8_t>(v, u);
        }
    CHECK(bottom > 0);
    CHECK(bottom_lane == bottom);
  }
  CHECK(um_frames == 10);
}
