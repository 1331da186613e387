#include "data/modality.h"

#include <opencv2/imgproc.hpp>

#include <cmath>
#include <set>
#include <stdexcept>

#include "data/lidar_images.h"

namespace roadfuse::data {

namespace {

cv::Mat require_single_float(std::string_view modality, const cv::Mat& raw) {
  if (raw.type() != CV_32F)
    throw std::runtime_error("normalize_modality '" + std::string(modality) +
                             "': expected a CV_32F map, got OpenCV type " + std::to_string(raw.type()));
  return raw;
}

cv::Mat normalize_rgb(const cv::Mat& raw, const LidarImageOptions&) {
  if (raw.type() != CV_8UC3)
    throw std::runtime_error("normalize_modality 'rgb': expected CV_8UC3 BGR, got OpenCV type " +
                             std::to_string(raw.type()));
  cv::Mat rgb, out;
  cv::cvtColor(raw, rgb, cv::COLOR_BGR2RGB);
  rgb.convertTo(out, CV_32FC3, 1.0 / 255.0);
  return out;
}

cv::Mat normalize_alt(const cv::Mat& raw, const LidarImageOptions&) {
  cv::Mat out;
  require_single_float("alt", raw).convertTo(out, CV_32F, 1.0 / 6.0, 3.0 / 6.0);
  return out;
}

cv::Mat normalize_adi(const cv::Mat& raw, const LidarImageOptions& options) {
  cv::Mat out;
  if (options.adi_scale == "log") {
    // ln(1 + adi / 2 mm) / ln(1 + 0.2 m / 2 mm): 0 at 0, 1 at 0.2 m per pixel as "linear".
    cv::Mat scaled;
    require_single_float("adi", raw).convertTo(scaled, CV_32F, 1.0 / 0.002);
    cv::max(scaled, 0.0, scaled);  // the ADI is >= 0; a negative value would give a NaN
    cv::log(scaled + 1.0, out);
    out /= std::log1p(0.2 / 0.002);
  } else if (options.adi_scale == "linear") {
    require_single_float("adi", raw).convertTo(out, CV_32F, 1.0 / 0.2);
  } else {
    throw std::logic_error("normalize_modality 'adi': unknown adi_scale \"" + options.adi_scale +
                           "\" (expected \"linear\" or \"log\")");
  }
  cv::min(out, 1.0, out);
  return out;
}

cv::Mat normalize_depth(const cv::Mat& raw, const LidarImageOptions&) {
  cv::Mat out;
  require_single_float("depth", raw).convertTo(out, CV_32F, 1.0 / 80.0);
  return out;
}

cv::Mat normalize_intensity(const cv::Mat& raw, const LidarImageOptions&) { return require_single_float("intensity", raw).clone(); }

// Heights above the road plane, m: [-3, 3] -> [0, 1] as the ALT, clamped.
cv::Mat normalize_bev_height(const cv::Mat& raw, const LidarImageOptions&) {
  cv::Mat out;
  require_single_float("bev_height", raw).convertTo(out, CV_32F, 1.0 / 6.0, 3.0 / 6.0);
  cv::min(cv::max(out, 0.0), 1.0, out);
  return out;
}

// ln(1 + n) / ln(65): 64 points and more in a cell saturate at 1.
cv::Mat normalize_bev_density(const cv::Mat& raw, const LidarImageOptions&) {
  cv::Mat out;
  require_single_float("bev_density", raw).convertTo(out, CV_32F, 1.0 / std::log(65.0));
  cv::min(out, 1.0, out);
  return out;
}

// ln(1 + var / 1e-4 m^2) / ln(1 + 1e4): 0 for a flat cell, 0.5 at a 10 cm spread, 1 at 1 m.
cv::Mat normalize_bev_variance(const cv::Mat& raw, const LidarImageOptions&) {
  cv::Mat scaled, out;
  require_single_float("bev_height_var", raw).convertTo(scaled, CV_32F, 1.0 / 1e-4);
  cv::max(scaled, 0.0, scaled);
  cv::log(scaled + 1.0, out);
  out /= std::log1p(1e4);
  cv::min(out, 1.0, out);
  return out;
}

// The stacked maps of LidarBev::stacked(), each channel on its own scale.
cv::Mat normalize_lidar_bev(const cv::Mat& raw, const LidarImageOptions& options) {
  if (raw.type() != CV_32FC(6))
    throw std::runtime_error("normalize_modality 'lidar_bev': expected a CV_32FC6 map, got OpenCV type " +
                             std::to_string(raw.type()));
  std::vector<cv::Mat> planes;
  cv::split(raw, planes);
  planes[0] = normalize_bev_height(planes[0], options);
  planes[1] = normalize_bev_height(planes[1], options);
  planes[3] = normalize_bev_density(planes[3], options);
  planes[4] = normalize_bev_variance(planes[4], options);
  cv::Mat out;
  cv::merge(planes, out);
  return out;
}

std::string quoted_names() {
  std::string out;
  for (const Modality& m : modalities()) out += (out.empty() ? "\"" : ", \"") + std::string(m.name) + "\"";
  return out;
}

}  // namespace

const std::vector<Modality>& modalities() {
  static const std::vector<Modality> table = {
      {"rgb", 3, Sensor::Camera, "camera image, RGB / 255", nullptr, normalize_rgb},
      {"alt", 1, Sensor::Lidar, "altitude: velodyne z interpolated, (z + 3) / 6", &LidarImages::alt,
       normalize_alt},
      {"adi", 1, Sensor::Lidar, "altitude difference (thesis eq. 3.4), min(adi / 0.2, 1) or, data.lidar.adi_scale \"log\", min(ln(1 + adi / 0.002) / ln(101), 1)",
       &LidarImages::adi, normalize_adi},
      {"depth", 1, Sensor::Lidar, "camera z interpolated, depth / 80", &LidarImages::depth,
       normalize_depth},
      {"intensity", 1, Sensor::Lidar, "reflectance interpolated, unchanged", &LidarImages::intensity,
       normalize_intensity},
      {"lidar_bev", 6, Sensor::Lidar,
       "BEV grid of the scan (data.view \"bev\" only), 6 channels per cell: max and min height above the road "
       "plane, (h + 3) / 6 clamped to [0, 1]; mean reflectance; min(ln(1 + n) / ln(65), 1) of the n points; "
       "min(ln(1 + var / 1e-4 m^2) / ln(1 + 1e4), 1) of the heights' variance; 1 where the cell is empty",
       nullptr, normalize_lidar_bev, true},
  };
  return table;
}

std::vector<std::string> modality_names() {
  std::vector<std::string> out;
  for (const Modality& m : modalities()) out.emplace_back(m.name);
  return out;
}

const Modality* find_modality(std::string_view name) {
  for (const Modality& m : modalities())
    if (m.name == name) return &m;
  return nullptr;
}

const Modality& modality(std::string_view name) {
  if (const Modality* m = find_modality(name)) return *m;
  throw std::runtime_error("unknown modality \"" + std::string(name) + "\" (expected one of " +
                           quoted_names() + ")");
}

int input_channels(const std::vector<std::string>& inputs) {
  int channels = 0;
  for (const auto& name : inputs) channels += modality(name).channels;
  return channels;
}

bool uses_lidar(const std::vector<std::string>& inputs) {
  for (const auto& name : inputs)
    if (modality(name).sensor == Sensor::Lidar) return true;
  return false;
}

bool is_bev_modality(std::string_view name) { return modality(name).bev_grid; }

void check_inputs(const std::vector<std::string>& inputs) {
  if (inputs.empty())
    throw std::runtime_error("data.inputs: needs at least one modality (one of " + quoted_names() + ")");
  std::set<std::string> seen;
  for (const auto& m : inputs) {
    if (!find_modality(m))
      throw std::runtime_error("data.inputs: unknown modality \"" + m + "\" (expected one of " +
                               quoted_names() + ")");
    if (!seen.insert(m).second) throw std::runtime_error("data.inputs: \"" + m + "\" appears twice");
  }
}

}  // namespace roadfuse::data
