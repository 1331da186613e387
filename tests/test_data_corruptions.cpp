// The corruption library (data/corruptions.h) on the real um_000000 frame of tests/data.
#include <catch2/catch.hpp>

#include <opencv2/core.hpp>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <string>

#include "data/cache.h"
#include "data/network_input.h"
#include "data/corruptions.h"
#include "data/kitti.h"
#include "data/modality.h"
#include "nn/rng.h"
#include "tests/test_helpers.h"

using namespace roadfuse::data;
using roadfuse::test::kKitti;

namespace {

RawInputs real_frame() {
  static const RawInputs raw = [] {
    RawInputs r;
    r.image = read_image(roadfuse::test::kRoadImage);
    r.cloud = read_point_cloud(roadfuse::test::kRoadBin);
    r.calib = read_calib(roadfuse::test::kRoadCalib);
    return r;
  }();
  RawInputs copy = raw;
  copy.image = raw.image.clone();
  return copy;
}

bool same_image(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0;
}

bool same_inputs(const RawInputs& a, const RawInputs& b) {
  return same_image(a.image, b.image) && a.cloud.xyzi == b.cloud.xyzi &&
         a.calib.Tr_velo_to_cam == b.calib.Tr_velo_to_cam && a.camera_missing == b.camera_missing &&
         a.lidar_missing == b.lidar_missing;
}

}  // namespace

TEST_CASE("data: every corruption at severity 0 is the identity", "[data][corruptions]") {
  const RawInputs clean = real_frame();
  for (const std::string& name : corruption_names()) {
    INFO(name);
    RawInputs raw = real_frame();
    corrupt(raw, name, 0, 7);
    CHECK(same_inputs(raw, clean));
  }
}

TEST_CASE("data: corruptions change their sensor's input and are deterministic for a seed",
          "[data][corruptions]") {
  const RawInputs clean = real_frame();
  // Those that draw random numbers differ with the seed.
  const std::map<std::string, bool> random = {
      {"night", true},          {"over_exposure", false}, {"fog", false},
      {"shadow", true},         {"motion_blur", false},   {"gaussian_noise", true},
      {"jpeg", false},          {"camera_missing", false}, {"beam_reduction", false},
      {"point_drop", true},     {"range_noise", true},    {"lidar_fog", true},
      {"sector_block", true},   {"lidar_missing", false}, {"misalignment", true},
      {"night_beams", true}};
  REQUIRE(random.size() == corruptions().size());
  for (const CorruptionInfo& info : corruptions()) {
    const std::string name(info.name);
    INFO(name);
    RawInputs a = real_frame(), b = real_frame(), c = real_frame();
    corrupt(a, name, 3, 11);
    corrupt(b, name, 3, 11);
    corrupt(c, name, 3, 12);
    CHECK(same_inputs(a, b));
    CHECK_FALSE(same_inputs(a, clean));
    CHECK(same_inputs(a, c) == !random.at(name));
    // Only the corruption's own sensor changes.
    const bool camera_changed = !same_image(a.image, clean.image);
    const bool lidar_changed =
        a.cloud.xyzi != clean.cloud.xyzi || a.calib.Tr_velo_to_cam != clean.calib.Tr_velo_to_cam;
    if (info.sensors == CorruptionSensors::Camera) CHECK_FALSE(lidar_changed);
    if (info.sensors == CorruptionSensors::Lidar) CHECK_FALSE(camera_changed);
    if (name == "misalignment") CHECK_FALSE(camera_changed);
    if (name == "night_beams") CHECK((camera_changed && lidar_changed));
  }
}

TEST_CASE("data: corruptions grow with severity by their physical parameter", "[data][corruptions]") {
  const RawInputs clean = real_frame();
  const double clean_brightness = cv::mean(clean.image)[0];
  double last_brightness = clean_brightness;
  size_t last_points = clean.cloud.size();
  for (int s = 1; s <= 5; ++s) {
    RawInputs night = real_frame(), drop = real_frame();
    corrupt(night, "night", s, 1);
    corrupt(drop, "point_drop", s, 1);
    const double brightness = cv::mean(night.image)[0];
    CHECK(brightness < last_brightness);
    CHECK(drop.cloud.size() < last_points);
    const double dropped = corruption("point_drop").severity[static_cast<size_t>(s - 1)];
    CHECK(double(drop.cloud.size()) / clean.cloud.size() == Approx(1 - dropped).margin(0.01));
    last_brightness = brightness;
    last_points = drop.cloud.size();
  }
  // Fog: the sky (top rows, infinite depth) goes to the airlight, the near road keeps more contrast.
  RawInputs fog = real_frame();
  corrupt(fog, "fog", 5, 1);
  const cv::Mat top = fog.image.rowRange(0, 20);
  cv::Mat grey_diff;
  cv::absdiff(top, cv::Scalar::all(204), grey_diff);
  CHECK(cv::mean(grey_diff)[0] < 2.0);
  cv::Scalar mean, top_std, bottom_std, clean_bottom_std;
  cv::meanStdDev(top, mean, top_std);
  cv::meanStdDev(fog.image.rowRange(355, 375), mean, bottom_std);
  cv::meanStdDev(clean.image.rowRange(355, 375), mean, clean_bottom_std);
  CHECK(bottom_std[0] > 0.3 * clean_bottom_std[0]);
  CHECK(bottom_std[0] < clean_bottom_std[0]);
  CHECK(top_std[0] < 1.0);
}

TEST_CASE("data: beam reduction keeps the expected share of a real KITTI scan", "[data][corruptions]") {
  const RawInputs clean = real_frame();
  // Every beam of the HDL-64E is there, each with a fair share of the points.
  std::vector<size_t> per_beam(64, 0);
  for (size_t i = 0; i < clean.cloud.size(); ++i)
    ++per_beam[static_cast<size_t>(hdl64_beam(clean.cloud.x(i), clean.cloud.y(i), clean.cloud.z(i)))];
  const double mean_per_beam = double(clean.cloud.size()) / 64;
  size_t populated = 0;
  for (size_t n : per_beam) populated += n > 0.3 * mean_per_beam;
  CHECK(populated >= 60);
  for (int s = 1; s <= 5; ++s) {
    RawInputs raw = real_frame();
    corrupt(raw, "beam_reduction", s, 0);
    const double beams = corruption("beam_reduction").severity[static_cast<size_t>(s - 1)];
    const double share = double(raw.cloud.size()) / clean.cloud.size();
    INFO("severity " << s << ": " << beams << " beams kept, share " << share);
    CHECK(share == Approx(beams / 64).epsilon(0.25));
  }
}

TEST_CASE("data: a missing sensor gives the model exactly zeros on that input", "[data][corruptions]") {
  DataOptions options;
  options.root = kKitti;
  options.inputs = {"rgb", "alt", "adi", "depth"};
  options.height = 32;
  options.width = 104;
  const FrameSource source = kitti_frame_source(options);
  const std::size_t plane = 32 * 104;
  auto plane_range = [&](const std::vector<float>& x, int first, int count) {
    return std::vector<float>(x.begin() + first * plane, x.begin() + (first + count) * plane);
  };
  auto all_zero = [](const std::vector<float>& v) {
    return std::all_of(v.begin(), v.end(), [](float f) { return f == 0.0f; });
  };
  const CorruptedFrame clean = load_corrupted_frame(kKitti, "training", "um_000000", {}, "lidar_missing", 0, 0);
  const std::vector<float> clean_input = corrupted_network_input(clean, options, source);
  // Severity 0 through this path is what the cache stores.
  CHECK(clean_input == network_input(load_frame(kKitti, "training", "um_000000"), options, source));

  const CorruptedFrame no_lidar = load_corrupted_frame(kKitti, "training", "um_000000", {}, "lidar_missing", 2, 0);
  CHECK(no_lidar.lidar_missing);
  const std::vector<float> a = corrupted_network_input(no_lidar, options, source);
  CHECK(all_zero(plane_range(a, 3, 3)));  // alt (which alone would be 0.5 at z = 0), adi, depth
  CHECK(plane_range(a, 0, 3) == plane_range(clean_input, 0, 3));

  const CorruptedFrame no_camera = load_corrupted_frame(kKitti, "training", "um_000000", {}, "camera_missing", 5, 0);
  CHECK(no_camera.camera_missing);
  const std::vector<float> b = corrupted_network_input(no_camera, options, source);
  CHECK(all_zero(plane_range(b, 0, 3)));
  CHECK(plane_range(b, 3, 3) == plane_range(clean_input, 3, 3));
  CHECK_FALSE(all_zero(plane_range(b, 3, 3)));
}

TEST_CASE("data: which models a corruption affects", "[data][corruptions]") {
  const std::vector<std::string> rgb = {"rgb"}, adi = {"adi"}, both = {"rgb", "adi"};
  CHECK(corruption_affects(corruption("night"), rgb));
  CHECK_FALSE(corruption_affects(corruption("night"), adi));
  CHECK_FALSE(corruption_affects(corruption("beam_reduction"), rgb));
  CHECK(corruption_affects(corruption("beam_reduction"), both));
  CHECK_FALSE(corruption_affects(corruption("misalignment"), rgb));
  CHECK(corruption_affects(corruption("misalignment"), adi));
  CHECK(corruption_affects(corruption("night_beams"), rgb));
  CHECK(corruption_affects(corruption("night_beams"), adi));
}

TEST_CASE("data: bad corruption names and severities are errors listing the valid ones",
          "[data][corruptions]") {
  using Catch::Matchers::Contains;
  CHECK(parse_corruption_list("all", "--corruptions") == corruption_names());
  CHECK(parse_corruption_list("fog,night", "--corruptions") == std::vector<std::string>{"fog", "night"});
  CHECK_THROWS_WITH(parse_corruption_list("night,snow", "--corruptions"),
                    Contains("--corruptions") && Contains("\"snow\"") && Contains("night, over_exposure") &&
                        Contains("night_beams"));
  CHECK_THROWS_WITH(parse_corruption_list("fog,fog", "--corruptions"), Contains("twice"));
  CHECK_THROWS_WITH(parse_corruption_list("fog,", "--corruptions"), Contains("empty"));
  CHECK(parse_severities("1-5", "--severities") == std::vector<int>{1, 2, 3, 4, 5});
  CHECK(parse_severities("0,2,4", "--severities") == std::vector<int>{0, 2, 4});
  CHECK_THROWS_WITH(parse_severities("1-6", "--severities"), Contains("--severities") && Contains("0..5"));
  CHECK_THROWS_WITH(parse_severities("-1", "--severities"), Contains("0..5"));
  CHECK_THROWS_WITH(parse_severities("x", "--severities"), Contains("0..5"));
  CHECK_THROWS_WITH(parse_severities("3-1", "--severities"), Contains("backwards"));
  RawInputs raw = real_frame();
  CHECK_THROWS_WITH(corrupt(raw, "haze", 1, 0), Contains("\"haze\"") && Contains("lidar_fog"));
  CHECK_THROWS_WITH(corrupt(raw, "fog", 6, 0), Contains("fog") && Contains("0..5"));
  // The image-only path refuses what needs the raw inputs.
  cv::Mat image = raw.image.clone();
  CHECK_THROWS_WITH(corrupt_image(image, "fog", 1, 0), Contains("raw inputs"));
  CHECK_THROWS_WITH(corrupt_image(image, "beam_reduction", 1, 0), Contains("raw inputs"));
}

TEST_CASE("data: robust training corrupts cached planes deterministically", "[data][corruptions]") {
  const int h = 24, w = 40;
  const std::size_t plane = static_cast<std::size_t>(h) * w;
  const std::vector<std::string> inputs = {"rgb", "adi", "alt"};
  std::vector<float> clean(5 * plane);
  roadfuse::nn::Rng fill(3);
  for (std::size_t i = 0; i < 3 * plane; ++i) clean[i] = static_cast<float>(1 + fill.below(254)) / 255.0f;
  for (std::size_t i = 3 * plane; i < clean.size(); ++i) clean[i] = 0.1f + 0.8f * fill.uniform();
  auto run = [&](const AugmentOptions& a, uint64_t seed) {
    std::vector<float> x = clean;
    corrupt_planes_online(a, seed, x.data(), inputs, h, w);
    return x;
  };
  auto zero = [&](const std::vector<float>& x, std::size_t first, std::size_t count) {
    return std::all_of(x.begin() + first * plane, x.begin() + (first + count) * plane,
                       [](float v) { return v == 0.0f; });
  };
  AugmentOptions off;
  CHECK(run(off, 1) == clean);
  off.corruptions = {"night"};
  off.corruption_probability = 0;
  CHECK(run(off, 1) == clean);

  AugmentOptions night;
  night.corruptions = {"night", "gaussian_noise"};
  night.corruption_probability = 1;
  CHECK(run(night, 5) == run(night, 5));
  CHECK(run(night, 5) != clean);
  CHECK(run(night, 5) != run(night, 6));
  const std::vector<float> x = run(night, 5);
  CHECK(std::equal(x.begin() + 3 * plane, x.end(), clean.begin() + 3 * plane));  // LiDAR untouched

  AugmentOptions missing;
  missing.corruptions = {"lidar_missing"};
  missing.corruption_probability = 1;
  const std::vector<float> y = run(missing, 2);
  CHECK(zero(y, 3, 2));
  CHECK(std::equal(y.begin(), y.begin() + 3 * plane, clean.begin()));

  // Modality dropout zeroes exactly one whole input; over seeds, each of them.
  AugmentOptions dropout;
  dropout.modality_dropout = 1;
  std::set<int> dropped;
  for (uint64_t seed = 0; seed < 40; ++seed) {
    const std::vector<float> z = run(dropout, seed);
    const bool rgb = zero(z, 0, 3), adi = zero(z, 3, 1), alt = zero(z, 4, 1);
    CHECK(int(rgb) + int(adi) + int(alt) == 1);
    dropped.insert(rgb ? 0 : adi ? 1 : 2);
  }
  CHECK(dropped.size() == 3);
  // A single input is never dropped (there would be nothing left to see).
  std::vector<float> single(clean.begin(), clean.begin() + 3 * plane);
  corrupt_planes_online(dropout, 1, single.data(), {"rgb"}, h, w);
  CHECK(std::equal(single.begin(), single.end(), clean.begin()));
}
