#include "data/augment.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <stdexcept>

#include "data/hash.h"

namespace roadfuse::data {

namespace {

// Applies `op` to every non-empty plane of a frame; `is_mask` selects nearest interpolation.
template <typename Op>
Frame map_planes(const Frame& frame, Op op) {
  Frame out;
  out.id = frame.id;
  out.category = frame.category;
  auto apply = [&](const cv::Mat& in, bool is_mask) {
    if (in.empty()) return cv::Mat();
    cv::Mat result;
    op(in, result, is_mask);
    return result;
  };
  out.rgb = apply(frame.rgb, false);
  out.road = apply(frame.road, true);
  out.valid = apply(frame.valid, true);
  out.lidar_valid = apply(frame.lidar_valid, true);
  for (const auto& [name, map] : frame.lidar) out.lidar[name] = apply(map, false);
  return out;
}

bool elastic_enabled(const AugmentOptions& o) { return o.elastic_alpha > 0.0; }
bool color_enabled(const AugmentOptions& o) { return o.brightness > 0.0 || o.contrast > 0.0; }

bool coin(nn::Rng& rng) { return (rng.next_u32() & 1u) != 0; }

void draw_parameters(const AugmentOptions& options, nn::Rng& rng, AugmentPlan& plan) {
  plan.elastic_seed = rng.next_u32();
  plan.contrast_alpha = 1.0 + rng.uniform(-1.0f, 1.0f) * options.contrast;
  plan.brightness_beta = rng.uniform(-1.0f, 1.0f) * options.brightness;
}

}  // namespace

Frame mirror(const Frame& frame) {
  return map_planes(frame, [](const cv::Mat& in, cv::Mat& out, bool) { cv::flip(in, out, 1); });
}

void elastic_maps(int height, int width, double alpha, double sigma, nn::Rng& rng, cv::Mat& map_x,
                  cv::Mat& map_y) {
  cv::Mat dx(height, width, CV_32F), dy(height, width, CV_32F);
  for (cv::Mat* field : {&dx, &dy})
    for (int y = 0; y < height; ++y) {
      float* row = field->ptr<float>(y);
      for (int x = 0; x < width; ++x) row[x] = rng.uniform(-1.0f, 1.0f);
    }
  if (sigma > 0.0) {
    cv::GaussianBlur(dx, dx, cv::Size(0, 0), sigma, sigma, cv::BORDER_REFLECT_101);
    cv::GaussianBlur(dy, dy, cv::Size(0, 0), sigma, sigma, cv::BORDER_REFLECT_101);
  }
  map_x.create(height, width, CV_32F);
  map_y.create(height, width, CV_32F);
  const float a = static_cast<float>(alpha);
  for (int y = 0; y < height; ++y) {
    const float* ddx = dx.ptr<float>(y);
    const float* ddy = dy.ptr<float>(y);
    float* mx = map_x.ptr<float>(y);
    float* my = map_y.ptr<float>(y);
    for (int x = 0; x < width; ++x) {
      mx[x] = static_cast<float>(x) + a * ddx[x];
      my[x] = static_cast<float>(y) + a * ddy[x];
    }
  }
}

Frame elastic(const Frame& frame, double alpha, double sigma, nn::Rng& rng) {
  if (frame.rgb.empty()) throw std::runtime_error("elastic: frame " + frame.id + " has no rgb image");
  cv::Mat map_x, map_y;
  elastic_maps(frame.rgb.rows, frame.rgb.cols, alpha, sigma, rng, map_x, map_y);
  return map_planes(frame, [&](const cv::Mat& in, cv::Mat& out, bool is_mask) {
    if (in.size() != frame.rgb.size())
      throw std::runtime_error("elastic: frame " + frame.id + ": a plane's size differs from rgb");
    cv::remap(in, out, map_x, map_y, is_mask ? cv::INTER_NEAREST : cv::INTER_LINEAR,
              cv::BORDER_REPLICATE);
  });
}

Frame brightness_contrast(const Frame& frame, double alpha, double beta) {
  Frame out = map_planes(frame, [](const cv::Mat& in, cv::Mat& result, bool) { result = in.clone(); });
  if (!frame.rgb.empty()) frame.rgb.convertTo(out.rgb, frame.rgb.depth(), alpha, beta * 255.0);
  return out;
}

AugmentPlan offline_plan(const AugmentOptions& options, uint64_t seed,
                         const std::string& source_id, int copy) {
  AugmentPlan plan;
  if (copy == 0) return plan;
  if (copy == 1 && options.mirror) {
    plan.mirror = true;
    return plan;
  }
  const bool elastic_on = elastic_enabled(options), color_on = color_enabled(options);
  // Without elastic or colour every further copy would repeat the original or the mirror.
  if (!elastic_on && !color_on)
    throw std::runtime_error("data.augment.copies: " + std::to_string(options.copies) +
                             " copies per frame need data.augment.elastic_alpha > 0 or "
                             "brightness/contrast > 0 (at most " +
                             std::to_string(options.mirror ? 2 : 1) + " distinct copies otherwise)");
  nn::Rng rng(seed_from_key("offline/" + std::to_string(seed) + "/" + source_id + "/" +
                            std::to_string(copy)));
  plan.mirror = options.mirror && coin(rng);
  do {
    plan.elastic = elastic_on && coin(rng);
    plan.color = color_on && coin(rng);
  } while (!plan.elastic && !plan.color);
  draw_parameters(options, rng, plan);
  return plan;
}

AugmentPlan online_plan(const AugmentOptions& options, uint64_t epoch_seed,
                        const std::string& source_id) {
  AugmentPlan plan;
  if (options.mode == "none") return plan;
  nn::Rng rng(seed_from_key("online/" + std::to_string(epoch_seed) + "/" + source_id));
  plan.mirror = coin(rng) && options.mirror;
  plan.elastic = coin(rng) && elastic_enabled(options);
  plan.color = coin(rng) && color_enabled(options);
  draw_parameters(options, rng, plan);
  return plan;
}

Frame apply_plan(const Frame& frame, const AugmentPlan& plan, const AugmentOptions& options) {
  Frame out = frame;
  if (plan.mirror) out = mirror(out);
  if (plan.elastic) {
    nn::Rng rng(plan.elastic_seed);
    out = elastic(out, options.elastic_alpha, options.elastic_sigma, rng);
  }
  if (plan.color) out = brightness_contrast(out, plan.contrast_alpha, plan.brightness_beta);
  return out;
}

void apply_plan_to_planes(const AugmentPlan& plan, const AugmentOptions& options, float* input,
                          int channels, int rgb_first, uint8_t* road, uint8_t* valid, int height,
                          int width) {
  const std::size_t plane = static_cast<std::size_t>(height) * width;
  auto for_each_plane = [&](auto op) {
    for (int c = 0; c < channels; ++c) op(cv::Mat(height, width, CV_32F, input + c * plane), false);
    op(cv::Mat(height, width, CV_8U, road), true);
    op(cv::Mat(height, width, CV_8U, valid), true);
  };
  if (plan.mirror) for_each_plane([](cv::Mat view, bool) { cv::flip(view.clone(), view, 1); });
  if (plan.elastic) {
    nn::Rng rng(plan.elastic_seed);
    cv::Mat map_x, map_y;
    elastic_maps(height, width, options.elastic_alpha, options.elastic_sigma, rng, map_x, map_y);
    for_each_plane([&](cv::Mat view, bool is_mask) {
      cv::Mat moved;
      cv::remap(view, moved, map_x, map_y, is_mask ? cv::INTER_NEAREST : cv::INTER_LINEAR,
                cv::BORDER_REPLICATE);
      moved.copyTo(view);
    });
  }
  if (plan.color && rgb_first >= 0) {
    const float a = static_cast<float>(plan.contrast_alpha), b = static_cast<float>(plan.brightness_beta);
    float* rgb = input + rgb_first * plane;
    for (std::size_t i = 0; i < 3 * plane; ++i) rgb[i] = std::clamp(a * rgb[i] + b, 0.0f, 1.0f);
  }
}

}  // namespace roadfuse::data
