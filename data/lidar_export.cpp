#include "data/lidar_export.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <stdexcept>

#include "data/calib.h"
#include "data/kitti.h"
#include "data/npy.h"
#include "data/pointcloud.h"
#include "nn/atomic_file.h"

namespace roadfuse::data {

namespace {

void write_png(const std::string& path, const cv::Mat& image) {
  std::vector<uint8_t> bytes;
  if (!cv::imencode(".png", image, bytes)) throw std::runtime_error(path + ": PNG encoding failed");
  nn::write_file_atomic(path, std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()));
}

// The raw values a modality's colour bar labels, with their units.
struct BarTick {
  float raw;
  const char* label;
};
std::vector<BarTick> bar_ticks(const std::string& modality, const LidarImageOptions& options) {
  if (modality == "alt") return {{-3, "-3 m"}, {-1.5f, "-1.5"}, {0, "0"}, {1.5f, "1.5"}, {3, "3 m"}};
  if (modality == "adi" && options.adi_scale == "log")
    return {{0, "0"}, {0.002f, "2 mm"}, {0.01f, "1 cm"}, {0.05f, "5 cm"}, {0.2f, "0.2 m/px"}};
  if (modality == "adi") return {{0, "0"}, {0.05f, "5 cm"}, {0.1f, "10 cm"}, {0.15f, "15 cm"}, {0.2f, "0.2 m/px"}};
  if (modality == "depth") return {{0, "0"}, {20, "20"}, {40, "40"}, {60, "60"}, {80, "80 m"}};
  return {{0, "0"}, {0.25f, "0.25"}, {0.5f, "0.5"}, {0.75f, "0.75"}, {1, "1"}};
}

// normalize_modality's [0, 1] range (as the network reads it: options.adi_scale) to a colour map,
// black outside the hull, with a colour bar below labelled in raw units.
cv::Mat colour_preview(const std::string& modality, const cv::Mat& raw, const cv::Mat& valid,
                       const LidarImageOptions& options) {
  cv::Mat scaled, grey, colour;
  normalize_modality(modality, raw, options).convertTo(scaled, CV_32F, 255.0);
  scaled.convertTo(grey, CV_8U);  // saturates to [0, 255]
  cv::applyColorMap(grey, colour, cv::COLORMAP_JET);
  colour.setTo(cv::Scalar::all(0), valid == 0);

  const int bar_h = 12, strip_h = 44, margin = 40;
  const int bar_w = std::max(16, colour.cols - 2 * margin);
  cv::Mat out(colour.rows + strip_h, colour.cols, CV_8UC3, cv::Scalar(255, 255, 255));
  colour.copyTo(out(cv::Rect(0, 0, colour.cols, colour.rows)));
  cv::Mat ramp(1, bar_w, CV_8U), ramp_colour;
  for (int x = 0; x < bar_w; ++x) ramp.at<uint8_t>(0, x) = cv::saturate_cast<uint8_t>(255.0 * x / (bar_w - 1));
  cv::applyColorMap(ramp, ramp_colour, cv::COLORMAP_JET);
  const int x0 = std::max(0, (colour.cols - bar_w) / 2), y0 = colour.rows + 6;
  cv::resize(ramp_colour, out(cv::Rect(x0, y0, bar_w, bar_h)), cv::Size(bar_w, bar_h), 0, 0, cv::INTER_NEAREST);
  const double font = colour.cols >= 600 ? 0.45 : 0.35;
  for (const BarTick& t : bar_ticks(modality, options)) {
    const cv::Mat one(1, 1, CV_32F, cv::Scalar(t.raw));
    const float at = std::clamp(normalize_modality(modality, one, options).at<float>(0, 0), 0.0f, 1.0f);
    const int x = x0 + static_cast<int>(std::lround(at * (bar_w - 1)));
    cv::line(out, cv::Point(x, y0 + bar_h), cv::Point(x, y0 + bar_h + 4), cv::Scalar(0, 0, 0), 1);
    int baseline = 0;
    const cv::Size size = cv::getTextSize(t.label, cv::FONT_HERSHEY_SIMPLEX, font, 1, &baseline);
    const int left = std::clamp(x - size.width / 2, 0, std::max(0, out.cols - size.width));
    cv::putText(out, t.label, cv::Point(left, y0 + bar_h + 6 + size.height), cv::FONT_HERSHEY_SIMPLEX, font,
                cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  return out;
}

}  // namespace

LidarExportResult export_lidar_images(const std::string& kitti_root, const std::string& split,
                                      const std::string& id, const std::string& out_dir,
                                      const LidarImageOptions& options, bool strict) {
  const KittiLayout layout(kitti_root, split);
  const cv::Mat image = read_image(layout.image_path(id));
  const Calib calib = read_calib(layout.calib_path(id));
  const std::string cloud_path = layout.velodyne_path(id);
  const PointCloud cloud = read_point_cloud(cloud_path);
  const LidarImages images = make_lidar_images(cloud, calib, image.cols, image.rows, options);
  const std::string no_coverage = warn_if_no_lidar_coverage(id, cloud_path, cloud, images);
  if (strict && !no_coverage.empty())
    throw std::runtime_error(no_coverage + " (an error with --strict)");

  std::error_code error;
  std::filesystem::create_directories(out_dir, error);
  if (!std::filesystem::is_directory(out_dir))
    throw std::runtime_error(out_dir + ": cannot create the output folder: " + error.message());
  LidarExportResult result;
  result.width = images.valid.cols;  // the image's, or the grid of options.resolution "network"
  result.height = images.valid.rows;
  result.in_image_points = images.points.in_image_count;
  result.kept_points = images.points.size();
  const std::string stem = (std::filesystem::path(out_dir) / id).string();
  auto npy = [&](const std::string& suffix, const cv::Mat& m) {
    write_npy(stem + suffix, m);
    result.files.push_back(stem + suffix);
  };
  auto png = [&](const std::string& suffix, const cv::Mat& m) {
    write_png(stem + suffix, m);
    result.files.push_back(stem + suffix);
  };
  npy("_alt.npy", images.alt);
  npy("_adi.npy", images.adi);
  npy("_depth.npy", images.depth);
  npy("_intensity.npy", images.intensity);
  npy("_sparse_alt.npy", images.sparse_alt);
  npy("_valid.npy", images.valid);
  png("_alt.png", colour_preview("alt", images.alt, images.valid, options));
  png("_adi.png", colour_preview("adi", images.adi, images.valid, options));
  png("_depth.png", colour_preview("depth", images.depth, images.valid, options));
  png("_intensity.png", colour_preview("intensity", images.intensity, images.valid, options));

  // Overlay: each kept point as a small disc, JET over depth with near points red.
  cv::Mat overlay = image.clone();  // on the maps' grid, where the points are
  if (overlay.size() != images.valid.size()) cv::resize(image, overlay, images.valid.size(), 0, 0, cv::INTER_AREA);
  for (size_t i = 0; i < images.points.size(); ++i) {
    const double t = std::clamp(1.0 - images.points.cam_z[i] / 40.0, 0.0, 1.0);
    cv::Mat swatch(1, 1, CV_8U, cv::Scalar(t * 255)), colour;
    cv::applyColorMap(swatch, colour, cv::COLORMAP_JET);
    const cv::Vec3b c = colour.at<cv::Vec3b>(0, 0);
    cv::circle(overlay, cv::Point(int(images.points.u[i]), int(images.points.v[i])), 1,
               cv::Scalar(c[0], c[1], c[2]), cv::FILLED);
  }
  png("_overlay.png", overlay);
  return result;
}

}  // namespace roadfuse::data
