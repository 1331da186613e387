#include <catch2/catch.hpp>

#include <opencv2/core.hpp>

#include <cmath>
#include <set>

#include "data/augment.h"

using namespace roadfuse;
using namespace roadfuse::data;

namespace {

// One smooth field encoded in every modality, so alignment can be checked after a transform.
double pattern(int x, int y) { return 0.5 + 0.4 * std::sin(x * 0.15 + 0.3) * std::cos(y * 0.11 - 0.2); }

Frame patterned_frame(int height = 48, int width = 64) {
  Frame f;
  f.id = "um_000007";
  f.category = "um";
  f.rgb.create(height, width, CV_8UC3);
  f.road.create(height, width, CV_8U);
  f.valid.create(height, width, CV_8U);
  f.lidar_valid.create(height, width, CV_8U);
  cv::Mat alt(height, width, CV_32F), depth(height, width, CV_32F);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const double v = pattern(x, y);
      f.rgb.at<cv::Vec3b>(y, x) = cv::Vec3b(cv::saturate_cast<uint8_t>(255 * v), 17,
                                            cv::saturate_cast<uint8_t>(255 * (1 - v)));
      alt.at<float>(y, x) = static_cast<float>(v);
      depth.at<float>(y, x) = static_cast<float>(5.0 + 20.0 * v);
      f.road.at<uint8_t>(y, x) = v > 0.5 ? 1 : 0;
      f.valid.at<uint8_t>(y, x) = v > 0.25 ? 1 : 0;
      f.lidar_valid.at<uint8_t>(y, x) = v < 0.75 ? 1 : 0;
    }
  f.lidar["alt"] = alt;
  f.lidar["depth"] = depth;
  return f;
}

double max_diff(const cv::Mat& a, const cv::Mat& b) {
  REQUIRE(a.size() == b.size());
  REQUIRE(a.type() == b.type());
  return cv::norm(a, b, cv::NORM_INF);
}

void require_identical(const Frame& a, const Frame& b, double float_tolerance = 0.0) {
  REQUIRE(max_diff(a.rgb, b.rgb) == 0.0);
  REQUIRE(max_diff(a.road, b.road) == 0.0);
  REQUIRE(max_diff(a.valid, b.valid) == 0.0);
  REQUIRE(max_diff(a.lidar_valid, b.lidar_valid) == 0.0);
  REQUIRE(a.lidar.size() == b.lidar.size());
  for (const auto& [name, map] : a.lidar) REQUIRE(max_diff(map, b.lidar.at(name)) <= float_tolerance);
}

AugmentOptions augment_config() {
  AugmentOptions o;
  o.mode = "offline";
  o.copies = 10;
  o.mirror = true;
  o.elastic_alpha = 34.0;
  o.elastic_sigma = 4.0;
  o.brightness = 0.2;
  o.contrast = 0.2;
  return o;
}

}  // namespace

TEST_CASE("data: mirror flips every plane and twice is the identity", "[data][augment]") {
  const Frame f = patterned_frame();
  const Frame m = mirror(f);
  const int w = f.rgb.cols;
  for (int y = 0; y < f.rgb.rows; y += 5)
    for (int x = 0; x < w; x += 3) {
      REQUIRE(m.rgb.at<cv::Vec3b>(y, x) == f.rgb.at<cv::Vec3b>(y, w - 1 - x));
      REQUIRE(m.lidar.at("alt").at<float>(y, x) == f.lidar.at("alt").at<float>(y, w - 1 - x));
      REQUIRE(m.road.at<uint8_t>(y, x) == f.road.at<uint8_t>(y, w - 1 - x));
      REQUIRE(m.valid.at<uint8_t>(y, x) == f.valid.at<uint8_t>(y, w - 1 - x));
      REQUIRE(m.lidar_valid.at<uint8_t>(y, x) == f.lidar_valid.at<uint8_t>(y, w - 1 - x));
    }
  REQUIRE(max_diff(m.lidar.at("alt"), f.lidar.at("alt")) > 0.1);
  require_identical(mirror(m), f);
  REQUIRE(m.id == f.id);
  REQUIRE(m.category == f.category);
}

TEST_CASE("data: elastic with alpha 0 is the identity", "[data][augment]") {
  const Frame f = patterned_frame();
  nn::Rng rng(5);
  require_identical(elastic(f, 0.0, 4.0, rng), f, 1e-6);
}

TEST_CASE("data: elastic keeps rgb, lidar maps and masks aligned", "[data][augment]") {
  const Frame f = patterned_frame();
  nn::Rng rng(11);
  const Frame e = elastic(f, 30.0, 3.0, rng);  // displacements of about 1.6 px rms
  const cv::Mat& alt = e.lidar.at("alt");
  // The transform really moves pixels.
  REQUIRE(max_diff(alt, f.lidar.at("alt")) > 0.05);
  int mask_disagreements = 0;
  for (int y = 0; y < alt.rows; ++y)
    for (int x = 0; x < alt.cols; ++x) {
      const float a = alt.at<float>(y, x);
      // Linear interpolation commutes with the affine maps between modalities.
      REQUIRE(std::abs(e.lidar.at("depth").at<float>(y, x) - (5.0f + 20.0f * a)) < 1e-3f);
      REQUIRE(std::abs(e.rgb.at<cv::Vec3b>(y, x)[0] - 255.0 * a) <= 1.5);
      REQUIRE(std::abs(e.rgb.at<cv::Vec3b>(y, x)[2] - 255.0 * (1 - a)) <= 1.5);
      REQUIRE(e.rgb.at<cv::Vec3b>(y, x)[1] == 17);
      // Masks come from the nearest source pixel, so they can only disagree with the
      // interpolated field where it is within about one pixel's change of the threshold.
      const uint8_t road = e.road.at<uint8_t>(y, x);
      REQUIRE((road == 0 || road == 1));
      if (road != (a > 0.5f ? 1 : 0)) {
        ++mask_disagreements;
        REQUIRE(std::abs(a - 0.5f) < 0.08f);
      }
      const uint8_t lv = e.lidar_valid.at<uint8_t>(y, x);
      if (lv != (a < 0.75f ? 1 : 0)) REQUIRE(std::abs(a - 0.75f) < 0.08f);
      const uint8_t v = e.valid.at<uint8_t>(y, x);
      if (v != (a > 0.25f ? 1 : 0)) REQUIRE(std::abs(a - 0.25f) < 0.08f);
    }
  REQUIRE(mask_disagreements < static_cast<int>(alt.total() / 20));
}

TEST_CASE("data: elastic is deterministic per rng seed", "[data][augment]") {
  const Frame f = patterned_frame();
  nn::Rng a(3), b(3), c(4);
  const Frame ea = elastic(f, 10.0, 4.0, a), eb = elastic(f, 10.0, 4.0, b), ec = elastic(f, 10.0, 4.0, c);
  require_identical(ea, eb);
  REQUIRE(max_diff(ea.lidar.at("alt"), ec.lidar.at("alt")) > 1e-3);
}

TEST_CASE("data: brightness/contrast changes rgb only, saturating", "[data][augment]") {
  Frame f = patterned_frame();
  f.rgb.at<cv::Vec3b>(0, 0) = cv::Vec3b(250, 3, 101);
  const Frame bright = brightness_contrast(f, 1.2, 0.1);
  REQUIRE(bright.rgb.at<cv::Vec3b>(0, 0) == cv::Vec3b(255, 29, 147));
  const Frame dark = brightness_contrast(f, 0.8, -0.1);
  REQUIRE(dark.rgb.at<cv::Vec3b>(0, 0)[1] == 0);
  REQUIRE(dark.rgb.at<cv::Vec3b>(0, 0)[2] == 55);  // 0.8 * 101 - 25.5 = 55.3
  REQUIRE(max_diff(bright.rgb, f.rgb) > 0);
  Frame same_rgb = bright;
  same_rgb.rgb = f.rgb;
  require_identical(same_rgb, f);
}

TEST_CASE("data: offline plans: original, mirror, then deterministic random combos", "[data][augment]") {
  const AugmentOptions o = augment_config();
  REQUIRE(o.copies == 10);
  REQUIRE(offline_plan(o, 0, "um_000001", 0).identity());
  const AugmentPlan m = offline_plan(o, 0, "um_000001", 1);
  REQUIRE((m.mirror && !m.elastic && !m.color));
  std::set<uint64_t> elastic_seeds;
  for (int copy = 2; copy < o.copies; ++copy) {
    const AugmentPlan p = offline_plan(o, 0, "um_000001", copy);
    REQUIRE((p.elastic || p.color));
    REQUIRE(std::abs(p.contrast_alpha - 1.0) <= 0.2);
    REQUIRE(std::abs(p.brightness_beta) <= 0.2);
    elastic_seeds.insert(p.elastic_seed);
    const AugmentPlan again = offline_plan(o, 0, "um_000001", copy);
    REQUIRE(again.elastic_seed == p.elastic_seed);
    REQUIRE(again.contrast_alpha == p.contrast_alpha);
    REQUIRE(again.mirror == p.mirror);
  }
  REQUIRE(elastic_seeds.size() == 8);
  REQUIRE(offline_plan(o, 0, "um_000002", 2).elastic_seed != offline_plan(o, 0, "um_000001", 2).elastic_seed);
  REQUIRE(offline_plan(o, 1, "um_000001", 2).elastic_seed != offline_plan(o, 0, "um_000001", 2).elastic_seed);

  AugmentOptions nothing = o;
  nothing.elastic_alpha = 0;
  nothing.brightness = nothing.contrast = 0;
  REQUIRE(offline_plan(nothing, 0, "um_000001", 1).mirror);
  REQUIRE_THROWS_WITH(offline_plan(nothing, 0, "um_000001", 2), Catch::Contains("data.augment.copies"));
  AugmentOptions no_mirror = o;
  no_mirror.mirror = false;
  for (int copy = 1; copy < 10; ++copy) REQUIRE_FALSE(offline_plan(no_mirror, 0, "uu_000001", copy).mirror);
}

TEST_CASE("data: online plans vary with the epoch seed; mode none is the identity", "[data][augment]") {
  AugmentOptions o = augment_config();
  o.mode = "online";
  int identities = 0, mirrors = 0;
  for (uint64_t epoch = 0; epoch < 64; ++epoch) {
    const AugmentPlan p = online_plan(o, epoch, "umm_000003");
    identities += p.identity();
    mirrors += p.mirror;
    REQUIRE(online_plan(o, epoch, "umm_000003").elastic_seed == p.elastic_seed);
  }
  REQUIRE(identities > 0);
  REQUIRE(identities < 20);
  REQUIRE(mirrors > 16);
  REQUIRE(mirrors < 48);
  o.mode = "none";
  for (uint64_t epoch = 0; epoch < 8; ++epoch) REQUIRE(online_plan(o, epoch, "umm_000003").identity());
}

TEST_CASE("data: a plan on normalised planes matches the plan on the frame", "[data][augment]") {
  const AugmentOptions o = augment_config();
  const Frame f = patterned_frame(40, 56);
  AugmentPlan plan;
  plan.mirror = plan.elastic = plan.color = true;
  plan.elastic_seed = 99;
  plan.contrast_alpha = 1.1;
  plan.brightness_beta = 0.05;
  const Frame expected = apply_plan(f, plan, o);
  const int h = f.rgb.rows, w = f.rgb.cols, plane = h * w;
  // Channels: alt, then rgb as R, G, B on [0, 1].
  std::vector<float> input(4 * plane);
  std::vector<uint8_t> road(plane), valid(plane);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int i = y * w + x;
      input[i] = f.lidar.at("alt").at<float>(y, x);
      const cv::Vec3b bgr = f.rgb.at<cv::Vec3b>(y, x);
      for (int c = 0; c < 3; ++c) input[(1 + c) * plane + i] = bgr[2 - c] / 255.0f;
      road[i] = f.road.at<uint8_t>(y, x);
      valid[i] = f.valid.at<uint8_t>(y, x);
    }
  apply_plan_to_planes(plan, o, input.data(), 4, 1, road.data(), valid.data(), h, w);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int i = y * w + x;
      REQUIRE(std::abs(input[i] - expected.lidar.at("alt").at<float>(y, x)) < 1e-6f);
      REQUIRE(road[i] == expected.road.at<uint8_t>(y, x));
      REQUIRE(valid[i] == expected.valid.at<uint8_t>(y, x));
      const cv::Vec3b bgr = expected.rgb.at<cv::Vec3b>(y, x);
      // The frame path rounds to 8 bits twice (remap, then colour); the planes stay float.
      for (int c = 0; c < 3; ++c) REQUIRE(std::abs(input[(1 + c) * plane + i] * 255.0f - bgr[2 - c]) < 2.5f);
    }
}


