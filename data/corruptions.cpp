// The corruption library (data/corruptions.h); docs/ROBUSTNESS.md has the physics per severity.
#include "data/corruptions.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <set>
#include <stdexcept>

#include "data/hash.h"
#include "data/kitti.h"
#include "nn/rng.h"

namespace roadfuse::data {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kGamma = 2.2;               // display gamma between 8-bit values and linear light
constexpr double kFullWellElectrons = 2000;  // electrons at a daylight white pixel (night)
constexpr double kReadNoiseElectrons = 4;
constexpr double kLidarHeight = 1.73;        // HDL-64E above the ground in KITTI (m)
constexpr double kFogAirlight = 0.8 * 255;   // the fog's own brightness, 8-bit grey
constexpr double kSkyDepth = 1000;           // depth of rays above the horizon (m)
constexpr double kShadowPolygons = 4;
constexpr double kClutterMaxRange = 10;      // fog backscatter returns lie in [1.5, 10] m
constexpr double kBackscatterDepth = 0.5;     // m of fog whose backscatter can beat the target's echo
constexpr double kClearRange = 120;          // HDL-64E range in clear air (m)
constexpr double kKoschmieder = 3.912;       // extinction beta = 3.912 / visibility (5 % contrast)

const std::vector<CorruptionInfo>& table() {
  using S = CorruptionSensors;
  static const std::vector<CorruptionInfo> rows = {
      {"night", S::Camera, "light level (fraction of daylight)", {0.5, 0.25, 0.12, 0.06, 0.03},
       "exposure x light level in linear light, photon shot noise (2000 e- full well) + 4 e- read noise, gamma 2.2", true},
      {"over_exposure", S::Camera, "exposure gain", {1.5, 2, 3, 4.5, 6},
       "linear light x gain, clipped at white", true},
      {"fog", S::Camera, "visibility (m)", {400, 200, 120, 70, 40},
       "Koschmieder: I = J t + A (1 - t), t = exp(-3.912 d / visibility), d from the densified LiDAR depth, else a flat ground 1.73 m below the LiDAR", false},
      {"shadow", S::Camera, "shadow transmittance", {0.6, 0.45, 0.3, 0.2, 0.1},
       "4 random polygons on the lower half of the image, linear light x transmittance", true},
      {"motion_blur", S::Camera, "blur length (% of image width)", {0.4, 0.8, 1.6, 2.4, 3.2},
       "horizontal box kernel of that length", true},
      {"gaussian_noise", S::Camera, "noise sigma (8-bit levels)", {4, 8, 16, 24, 36},
       "i.i.d. Gaussian noise per pixel and channel", true},
      {"jpeg", S::Camera, "JPEG quality", {50, 25, 15, 10, 5},
       "encode and decode as JPEG", true},
      {"camera_missing", S::Camera, "camera output (missing at every severity)", {1, 1, 1, 1, 1},
       "black frame; the network's camera planes are exactly 0", true},
      {"beam_reduction", S::Lidar, "beams kept of 64", {32, 16, 8, 4, 2},
       "beam from each point's elevation (HDL-64E blocks as KITTI scans show them), every (64/kept)-th beam kept", false},
      {"point_drop", S::Lidar, "share of points dropped", {0.2, 0.4, 0.6, 0.8, 0.9},
       "each point dropped independently", false},
      {"range_noise", S::Lidar, "range noise sigma (m)", {0.02, 0.05, 0.1, 0.2, 0.4},
       "Gaussian noise on each point's range, along its ray", false},
      {"lidar_fog", S::Lidar, "visibility (m)", {400, 200, 120, 70, 40},
       "backscatter clutter at 1.5-10 m with p = 1 - exp(-0.5 m x beta); else detected with min(1, exp(-2 beta r) (120 m / r)^2), beta = 3.912 / visibility", false},
      {"sector_block", S::Lidar, "blocked azimuth sector (deg)", {10, 20, 40, 60, 90},
       "no point in a sector centred at a random azimuth in [-30, 30] deg (the camera's view)", false},
      {"lidar_missing", S::Lidar, "LiDAR output (missing at every severity)", {1, 1, 1, 1, 1},
       "no points; the network's LiDAR planes are exactly 0", true},
      {"misalignment", S::Both, "rotation error (deg; translation 0.1 m per deg)", {0.25, 0.5, 1, 2, 3},
       "a rotation about a random axis and a translation in a random direction added to Tr_velo_to_cam", false},
      {"night_beams", S::Both, "severity of night and of beam_reduction", {1, 2, 3, 4, 5},
       "night and beam_reduction together, each at the same severity", false},
  };
  return rows;
}

std::string valid_names() {
  std::string names;
  for (const CorruptionInfo& c : table()) names += (names.empty() ? "" : ", ") + std::string(c.name);
  return names;
}

// 8-bit value <-> linear light, through a lookup table for the forward direction.
const std::array<float, 256>& to_linear_table() {
  static const std::array<float, 256> lut = [] {
    std::array<float, 256> t{};
    for (int i = 0; i < 256; ++i) t[static_cast<std::size_t>(i)] = static_cast<float>(std::pow(i / 255.0, kGamma));
    return t;
  }();
  return lut;
}
uint8_t to_byte(double linear) {
  const double v = 255.0 * std::pow(std::clamp(linear, 0.0, 1.0), 1.0 / kGamma);
  return static_cast<uint8_t>(std::lround(v));
}
uint8_t saturate_byte(double v) { return static_cast<uint8_t>(std::lround(std::clamp(v, 0.0, 255.0))); }

// Applies f(linear value, rng) to every byte of the image, row-major, channel by channel.
template <typename F>
void map_linear(cv::Mat& bgr, F f) {
  const auto& lut = to_linear_table();
  for (int y = 0; y < bgr.rows; ++y) {
    uint8_t* row = bgr.ptr<uint8_t>(y);
    for (int i = 0; i < bgr.cols * bgr.channels(); ++i) row[i] = to_byte(f(lut[row[i]]));
  }
}

void night(cv::Mat& bgr, double light, nn::Rng& rng) {
  map_linear(bgr, [&](double linear) {
    const double electrons = linear * light * kFullWellElectrons;
    const double noisy = electrons + std::sqrt(electrons) * rng.normal() + kReadNoiseElectrons * rng.normal();
    return noisy / kFullWellElectrons;
  });
}

void shadow(cv::Mat& bgr, double transmittance, nn::Rng& rng) {
  cv::Mat mask = cv::Mat::zeros(bgr.size(), CV_8U);
  const double w = bgr.cols, h = bgr.rows;
  for (int p = 0; p < kShadowPolygons; ++p) {
    const double cx = rng.uniform(0.0f, 1.0f) * w, cy = (0.55 + 0.45 * rng.uniform()) * h;
    const double radius = (0.05 + 0.12 * rng.uniform()) * w;
    const int corners = 5 + static_cast<int>(rng.below(4));
    std::vector<cv::Point> polygon;
    for (int k = 0; k < corners; ++k) {
      // Corners at increasing angles keep the polygon simple (star-shaped around its centre).
      const double angle = 2 * kPi * (k + 0.8 * rng.uniform()) / corners;
      const double r = radius * (0.5 + 0.5 * rng.uniform());
      polygon.emplace_back(static_cast<int>(std::lround(cx + r * std::cos(angle))),
                           static_cast<int>(std::lround(cy + 0.5 * r * std::sin(angle))));
    }
    cv::fillPoly(mask, std::vector<std::vector<cv::Point>>{polygon}, cv::Scalar(1));
  }
  const auto& lut = to_linear_table();
  for (int y = 0; y < bgr.rows; ++y) {
    uint8_t* row = bgr.ptr<uint8_t>(y);
    const uint8_t* m = mask.ptr<uint8_t>(y);
    for (int x = 0; x < bgr.cols; ++x)
      if (m[x])
        for (int c = 0; c < 3; ++c) row[3 * x + c] = to_byte(lut[row[3 * x + c]] * transmittance);
  }
}

void motion_blur(cv::Mat& bgr, double percent_of_width) {
  const int length = std::max(1, static_cast<int>(std::lround(percent_of_width / 100.0 * bgr.cols)));
  if (length == 1) return;
  const cv::Mat kernel = cv::Mat::ones(1, length, CV_32F) / static_cast<float>(length);
  cv::Mat out;
  cv::filter2D(bgr, out, -1, kernel, cv::Point(-1, -1), 0, cv::BORDER_REFLECT);
  bgr = out;
}

void gaussian_noise(cv::Mat& bgr, double sigma, nn::Rng& rng) {
  for (int y = 0; y < bgr.rows; ++y) {
    uint8_t* row = bgr.ptr<uint8_t>(y);
    for (int i = 0; i < bgr.cols * 3; ++i) row[i] = saturate_byte(row[i] + sigma * rng.normal());
  }
}

void jpeg(cv::Mat& bgr, double quality) {
  std::vector<uint8_t> bytes;
  cv::imencode(".jpg", bgr, bytes, {cv::IMWRITE_JPEG_QUALITY, static_cast<int>(quality)});
  bgr = cv::imdecode(bytes, cv::IMREAD_COLOR);
}

// Depth (rectified camera z, m) of each pixel's ray where it meets a flat ground kLidarHeight
// below the LiDAR; kSkyDepth above the horizon.
cv::Mat flat_ground_depth(const Calib& calib, int width, int height) {
  const Eigen::Matrix4d rect_to_velo = calib.velo_to_rect_cam().inverse();
  const Eigen::Vector3d centre = rect_to_velo.block<3, 1>(0, 3);
  const double fx = calib.P2(0, 0), fy = calib.P2(1, 1), cx = calib.P2(0, 2), cy = calib.P2(1, 2);
  cv::Mat depth(height, width, CV_32F);
  for (int v = 0; v < height; ++v)
    for (int u = 0; u < width; ++u) {
      const Eigen::Vector3d ray_rect((u + 0.5 - cx) / fx, (v + 0.5 - cy) / fy, 1.0);  // z = 1
      const Eigen::Vector3d ray = rect_to_velo.block<3, 3>(0, 0) * ray_rect;
      double d = kSkyDepth;
      if (ray.z() < 0) d = std::min(kSkyDepth, (-kLidarHeight - centre.z()) / ray.z());
      depth.at<float>(v, u) = static_cast<float>(std::max(0.0, d));
    }
  return depth;
}

// Depth of each pixel for fog: the densified LiDAR depth inside the hull of the projected points
// (buildings, cars, trees it reaches), the flat ground (and the sky) elsewhere.
cv::Mat fog_depth(const cv::Mat& bgr, const PointCloud& cloud, const Calib& calib) {
  cv::Mat depth = flat_ground_depth(calib, bgr.cols, bgr.rows);
  if (cloud.size() == 0) return depth;
  const LidarImages lidar = make_lidar_images(cloud, calib, bgr.cols, bgr.rows);
  for (int y = 0; y < bgr.rows; ++y) {
    float* d = depth.ptr<float>(y);
    const float* l = lidar.depth.ptr<float>(y);
    const uint8_t* inside = lidar.valid.ptr<uint8_t>(y);
    for (int x = 0; x < bgr.cols; ++x)
      if (inside[x] && l[x] > 0) d[x] = l[x];
  }
  return depth;
}

void fog(cv::Mat& bgr, const cv::Mat& depth, double visibility) {
  const double beta = kKoschmieder / visibility;
  for (int y = 0; y < bgr.rows; ++y) {
    uint8_t* row = bgr.ptr<uint8_t>(y);
    const float* d = depth.ptr<float>(y);
    for (int x = 0; x < bgr.cols; ++x) {
      const double t = std::exp(-beta * d[x]);
      for (int c = 0; c < 3; ++c) row[3 * x + c] = saturate_byte(row[3 * x + c] * t + kFogAirlight * (1 - t));
    }
  }
}

// --- LiDAR ---

// Keeps the points for which keep(i) is true, in order.
template <typename Keep>
void filter_points(PointCloud& cloud, Keep keep) {
  std::vector<float> kept;
  kept.reserve(cloud.xyzi.size());
  for (size_t i = 0; i < cloud.size(); ++i)
    if (keep(i)) kept.insert(kept.end(), cloud.xyzi.begin() + 4 * i, cloud.xyzi.begin() + 4 * i + 4);
  cloud.xyzi = std::move(kept);
}

double range_of(const PointCloud& cloud, size_t i) {
  return std::sqrt(double(cloud.x(i)) * cloud.x(i) + double(cloud.y(i)) * cloud.y(i) + double(cloud.z(i)) * cloud.z(i));
}

void scale_point(PointCloud& cloud, size_t i, double factor) {
  for (int k = 0; k < 3; ++k) cloud.xyzi[4 * i + k] = static_cast<float>(cloud.xyzi[4 * i + k] * factor);
}

void beam_reduction(PointCloud& cloud, int beams_kept) {
  const int stride = 64 / beams_kept;
  filter_points(cloud, [&](size_t i) { return hdl64_beam(cloud.x(i), cloud.y(i), cloud.z(i)) % stride == 0; });
}

// Each point: with probability 1 - exp(-beta x kBackscatterDepth) the fog in front of the sensor
// scatters back first (a clutter return on the ray at 1.5 m .. min(r, 10 m)); otherwise the
// target's echo, weakened by two-way extinction and spreading, is detected with probability
// min(1, exp(-2 beta r) (kClearRange / r)^2).
void lidar_fog(PointCloud& cloud, double visibility, nn::Rng& rng) {
  const double beta = kKoschmieder / visibility;
  const double clutter_probability = 1 - std::exp(-beta * kBackscatterDepth);
  std::vector<float> out;
  out.reserve(cloud.xyzi.size());
  for (size_t i = 0; i < cloud.size(); ++i) {
    const double r = range_of(cloud, i);
    const float* p = &cloud.xyzi[4 * i];
    if (rng.uniform() < clutter_probability) {
      if (r <= 1.5) continue;
      const double clutter = 1.5 + (std::min(r, kClutterMaxRange) - 1.5) * rng.uniform();
      const double f = clutter / r;
      out.insert(out.end(), {static_cast<float>(p[0] * f), static_cast<float>(p[1] * f),
                             static_cast<float>(p[2] * f), 0.05f * rng.uniform()});
      continue;
    }
    const double detected = r > 0 ? std::exp(-2 * beta * r) * (kClearRange / r) * (kClearRange / r) : 1.0;
    if (rng.uniform() < detected) out.insert(out.end(), p, p + 4);
  }
  cloud.xyzi = std::move(out);
}

void misalignment(Calib& calib, double rotation_deg, nn::Rng& rng) {
  auto random_unit = [&] {
    Eigen::Vector3d v;
    do v = Eigen::Vector3d(rng.normal(), rng.normal(), rng.normal());
    while (v.norm() < 1e-6);
    return Eigen::Vector3d(v.normalized());
  };
  const Eigen::Vector3d axis = random_unit();
  const Eigen::Vector3d direction = random_unit();
  const Eigen::Matrix3d rotation = Eigen::AngleAxisd(rotation_deg * kPi / 180, axis).toRotationMatrix();
  const Eigen::Vector3d translation = direction * (0.1 * rotation_deg);
  // The error acts in the camera frame: x_cam' = R (Tr x) + t.
  calib.Tr_velo_to_cam.block<3, 3>(0, 0) = rotation * calib.Tr_velo_to_cam.block<3, 3>(0, 0);
  calib.Tr_velo_to_cam.col(3) = rotation * calib.Tr_velo_to_cam.col(3) + translation;
}

void camera_corruption(cv::Mat& bgr, const PointCloud* cloud, const Calib* calib, std::string_view name,
                       double value, nn::Rng& rng) {
  if (name == "night") night(bgr, value, rng);
  else if (name == "over_exposure") map_linear(bgr, [&](double linear) { return linear * value; });
  else if (name == "fog") fog(bgr, fog_depth(bgr, *cloud, *calib), value);
  else if (name == "shadow") shadow(bgr, value, rng);
  else if (name == "motion_blur") motion_blur(bgr, value);
  else if (name == "gaussian_noise") gaussian_noise(bgr, value, rng);
  else if (name == "jpeg") jpeg(bgr, value);
  else if (name == "camera_missing") bgr.setTo(cv::Scalar::all(0));
  else throw std::logic_error("camera_corruption: " + std::string(name));
}

}  // namespace

int hdl64_beam(float x, float y, float z) {
  const double elevation = std::atan2(double(z), std::sqrt(double(x) * x + double(y) * y)) * 180 / kPi;
  // The two blocks as KITTI's scans show them seen from the velodyne origin (the datasheet's
  // +2..-24.8 deg, shifted and stretched by the mounting and the lasers' offsets): the lower 32
  // beams are sharp clusters from -8.5 to -23.65 deg; the upper 32 span +3.5 to -8.0 deg.
  constexpr double upper_top = 3.5, upper_bottom = -8.0, lower_top = -8.5, lower_bottom = -23.65;
  constexpr double upper_step = (upper_top - upper_bottom) / 31, lower_step = (lower_top - lower_bottom) / 31;
  if (elevation > (upper_bottom + lower_top) / 2) {
    const long b = std::lround((upper_top - elevation) / upper_step);
    return static_cast<int>(std::clamp(b, 0L, 31L));
  }
  const long b = std::lround((lower_top - elevation) / lower_step);
  return 32 + static_cast<int>(std::clamp(b, 0L, 31L));
}

const std::vector<CorruptionInfo>& corruptions() { return table(); }

std::vector<std::string> corruption_names() {
  std::vector<std::string> names;
  for (const CorruptionInfo& c : table()) names.emplace_back(c.name);
  return names;
}

const CorruptionInfo* find_corruption(std::string_view name) {
  for (const CorruptionInfo& c : table())
    if (c.name == name) return &c;
  return nullptr;
}

const CorruptionInfo& corruption(std::string_view name, const std::string& where) {
  if (const CorruptionInfo* c = find_corruption(name)) return *c;
  throw std::runtime_error(where + ": unknown corruption \"" + std::string(name) +
                           "\" (expected one of " + valid_names() + ", or all)");
}

std::vector<std::string> parse_corruption_list(const std::string& list, const std::string& where) {
  if (list == "all") return corruption_names();
  std::vector<std::string> names;
  std::set<std::string> seen;
  size_t begin = 0;
  while (begin <= list.size()) {
    const size_t end = std::min(list.find(',', begin), list.size());
    const std::string name = list.substr(begin, end - begin);
    if (name.empty())
      throw std::runtime_error(where + ": empty corruption name in \"" + list + "\" (expected a comma-separated list of " + valid_names() + ", or all)");
    corruption(name, where);
    if (!seen.insert(name).second) throw std::runtime_error(where + ": corruption \"" + name + "\" is listed twice");
    names.push_back(name);
    begin = end + 1;
  }
  return names;
}

void check_severity(int severity, const std::string& where) {
  if (severity < 0 || severity > 5)
    throw std::runtime_error(where + ": severity " + std::to_string(severity) +
                             " is out of range (expected 0..5: 0 the identity, 1 mild to 5 severe)");
}

std::vector<int> parse_severities(const std::string& text, const std::string& where) {
  auto number = [&](const std::string& s) {
    size_t used = 0;
    int v = 0;
    try {
      v = std::stoi(s, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (s.empty() || used != s.size())
      throw std::runtime_error(where + ": \"" + text + "\" is not a severity list (expected e.g. 1-5, 3 or 1,3,5 with severities in 0..5)");
    check_severity(v, where);
    return v;
  };
  std::vector<int> out;
  size_t begin = 0;
  while (begin <= text.size()) {
    const size_t end = std::min(text.find(',', begin), text.size());
    const std::string part = text.substr(begin, end - begin);
    const size_t dash = part.find('-', 1);
    if (dash != std::string::npos) {
      const int from = number(part.substr(0, dash)), to = number(part.substr(dash + 1));
      if (from > to) throw std::runtime_error(where + ": range \"" + part + "\" runs backwards (expected e.g. 1-5)");
      for (int s = from; s <= to; ++s) out.push_back(s);
    } else {
      out.push_back(number(part));
    }
    begin = end + 1;
  }
  std::vector<int> sorted = out;
  std::sort(sorted.begin(), sorted.end());
  if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end())
    throw std::runtime_error(where + ": \"" + text + "\" lists a severity twice");
  return out;
}

bool corruption_affects(const CorruptionInfo& info, const std::vector<std::string>& inputs) {
  bool camera = false, lidar = false;
  for (const std::string& input : inputs) (modality(input).sensor == Sensor::Camera ? camera : lidar) = true;
  if (info.name == "night_beams") return camera || lidar;
  if (info.sensors == CorruptionSensors::Camera) return camera;
  return lidar;  // LiDAR corruptions, and the misalignment (the camera image itself is unchanged)
}

uint64_t corruption_seed(uint64_t seed, std::string_view name, int severity, std::string_view frame_id) {
  return seed_from_key(std::to_string(seed) + "/" + std::string(name) + "/" + std::to_string(severity) +
                       "/" + std::string(frame_id));
}

void corrupt(RawInputs& raw, std::string_view name, int severity, uint64_t seed) {
  const CorruptionInfo& info = corruption(name);
  check_severity(severity, std::string(name));
  if (severity == 0) return;
  const double value = info.severity[static_cast<std::size_t>(severity - 1)];
  nn::Rng rng(seed);
  if (info.sensors == CorruptionSensors::Camera) {
    camera_corruption(raw.image, &raw.cloud, &raw.calib, name, value, rng);
    if (name == "camera_missing") raw.camera_missing = true;
  } else if (name == "beam_reduction") {
    beam_reduction(raw.cloud, static_cast<int>(value));
  } else if (name == "point_drop") {
    filter_points(raw.cloud, [&](size_t) { return rng.uniform() >= value; });
  } else if (name == "range_noise") {
    for (size_t i = 0; i < raw.cloud.size(); ++i) {
      const double r = range_of(raw.cloud, i), noisy = r + value * rng.normal();
      if (r > 0) scale_point(raw.cloud, i, std::max(0.0, noisy) / r);
    }
  } else if (name == "lidar_fog") {
    lidar_fog(raw.cloud, value, rng);
  } else if (name == "sector_block") {
    const double centre = -30 + 60 * rng.uniform();
    filter_points(raw.cloud, [&](size_t i) {
      const double azimuth = std::atan2(double(raw.cloud.y(i)), double(raw.cloud.x(i))) * 180 / kPi;
      double off = std::fmod(std::abs(azimuth - centre), 360.0);
      off = std::min(off, 360 - off);
      return off > value / 2;
    });
  } else if (name == "lidar_missing") {
    raw.cloud.xyzi.clear();
    raw.lidar_missing = true;
  } else if (name == "misalignment") {
    misalignment(raw.calib, value, rng);
  } else if (name == "night_beams") {
    corrupt(raw, "night", severity, seed_from_key(std::to_string(seed) + "/night"));
    corrupt(raw, "beam_reduction", severity, seed_from_key(std::to_string(seed) + "/beams"));
  } else {
    throw std::logic_error("corrupt: no implementation for " + std::string(name));
  }
}

void corrupt_image(cv::Mat& bgr, std::string_view name, int severity, uint64_t seed) {
  const CorruptionInfo& info = corruption(name);
  check_severity(severity, std::string(name));
  if (info.sensors != CorruptionSensors::Camera || !info.on_planes)
    throw std::runtime_error(std::string(name) + ": needs the raw inputs (point cloud or calib), not only the image");
  if (severity == 0) return;
  nn::Rng rng(seed);
  camera_corruption(bgr, nullptr, nullptr, name, info.severity[static_cast<std::size_t>(severity - 1)], rng);
}

void zero_sensor_planes(float* input, const std::vector<std::string>& inputs, int height, int width,
                        Sensor sensor) {
  const std::size_t plane = static_cast<std::size_t>(height) * width;
  std::size_t offset = 0;
  for (const std::string& name : inputs) {
    const Modality& m = modality(name);
    const std::size_t size = plane * static_cast<std::size_t>(m.channels);
    if (m.sensor == sensor) std::fill(input + offset, input + offset + size, 0.0f);
    offset += size;
  }
}

CorruptedFrame load_corrupted_frame(const std::string& root, const std::string& split,
                                    const std::string& id, const LidarImageOptions& options,
                                    std::string_view name, int severity, uint64_t seed,
                                    const Frame* clean_lidar) {
  const CorruptionInfo& info = corruption(name);
  check_severity(severity, std::string(name));
  const KittiLayout layout(root, split);
  CorruptedFrame out;
  Frame& frame = out.frame;
  frame.id = id;
  frame.category = frame_category(id);
  RawInputs raw;
  raw.image = read_image(layout.image_path(id));
  if (layout.has_gt(id)) read_road_gt(layout.gt_path(id), frame.road, frame.valid);
  raw.calib = read_calib(layout.calib_path(id));
  const std::string cloud_path = layout.velodyne_path(id);
  raw.cloud = read_point_cloud(cloud_path);
  corrupt(raw, name, severity, corruption_seed(seed, name, severity, id));
  frame.rgb = raw.image;
  if (clean_lidar && info.sensors == CorruptionSensors::Camera) {
    if (clean_lidar->id != id)
      throw std::logic_error("load_corrupted_frame: clean LiDAR maps of " + clean_lidar->id + " for " + id);
    frame.lidar = clean_lidar->lidar;  // cv::Mat headers: the maps are shared, not copied
    frame.lidar_valid = clean_lidar->lidar_valid;
    frame.lidar_warning = clean_lidar->lidar_warning;
    out.camera_missing = raw.camera_missing;
    out.lidar_missing = raw.lidar_missing;
    return out;
  }
  const LidarImages images = make_lidar_images(raw.cloud, raw.calib, frame.rgb.cols, frame.rgb.rows, options);
  // A dropped sensor is the point of lidar_missing: no warning per frame for it.
  if (!raw.lidar_missing)
    frame.lidar_warning = warn_if_no_lidar_coverage(id, cloud_path + " (" + std::string(name) + " " +
                                                            std::to_string(severity) + ")", raw.cloud, images);
  for (const Modality& m : modalities())
    if (m.lidar_map) frame.lidar[std::string(m.name)] = images.*m.lidar_map;
  frame.lidar_valid = images.valid;
  out.camera_missing = raw.camera_missing;
  out.lidar_missing = raw.lidar_missing;
  return out;
}

std::vector<float> corrupted_network_input(const CorruptedFrame& frame, const DataOptions& options,
                                           const FrameSource& source) {
  std::vector<float> input = network_input(frame.frame, options, source);
  if (frame.camera_missing)
    zero_sensor_planes(input.data(), options.inputs, options.height, options.width, Sensor::Camera);
  if (frame.lidar_missing)
    zero_sensor_planes(input.data(), options.inputs, options.height, options.width, Sensor::Lidar);
  return input;
}

std::vector<std::string> plane_corruption_names() {
  std::vector<std::string> names;
  for (const CorruptionInfo& c : table())
    if (c.on_planes) names.emplace_back(c.name);
  return names;
}

void corrupt_planes_online(const AugmentOptions& augment, uint64_t seed, float* input,
                           const std::vector<std::string>& inputs, int height, int width) {
  nn::Rng rng(seed);
  const std::size_t plane = static_cast<std::size_t>(height) * width;
  if (!augment.corruptions.empty() && rng.uniform() < augment.corruption_probability) {
    const std::string& name = augment.corruptions[rng.below(static_cast<uint32_t>(augment.corruptions.size()))];
    const int severity = 1 + static_cast<int>(rng.below(5));
    const uint64_t corruption_seed_value = rng.next_u32();
    if (name == "camera_missing") {
      zero_sensor_planes(input, inputs, height, width, Sensor::Camera);
    } else if (name == "lidar_missing") {
      zero_sensor_planes(input, inputs, height, width, Sensor::Lidar);
    } else {
      std::size_t offset = 0;
      for (const std::string& m : inputs) {
        if (m == "rgb") {
          // RGB planes <-> an 8-bit BGR image (the cache's RGB is 8-bit / 255).
          cv::Mat bgr(height, width, CV_8UC3);
          for (std::size_t p = 0; p < plane; ++p)
            for (int c = 0; c < 3; ++c)
              bgr.data[3 * p + static_cast<std::size_t>(2 - c)] =
                  saturate_byte(255.0 * input[offset + static_cast<std::size_t>(c) * plane + p]);
          corrupt_image(bgr, name, severity, corruption_seed_value);
          for (std::size_t p = 0; p < plane; ++p)
            for (int c = 0; c < 3; ++c)
              input[offset + static_cast<std::size_t>(c) * plane + p] =
                  bgr.data[3 * p + static_cast<std::size_t>(2 - c)] / 255.0f;
        }
        offset += plane * static_cast<std::size_t>(modality(m).channels);
      }
    }
  }
  if (inputs.size() > 1 && rng.uniform() < augment.modality_dropout) {
    const std::size_t dropped = rng.below(static_cast<uint32_t>(inputs.size()));
    std::size_t offset = 0;
    for (std::size_t k = 0; k < inputs.size(); ++k) {
      const std::size_t size = plane * static_cast<std::size_t>(modality(inputs[k]).channels);
      if (k == dropped) std::fill(input + offset, input + offset + size, 0.0f);
      offset += size;
    }
  }
}

}  // namespace roadfuse::data
