// Heat map and contact sheet of the corruption benchmark (eval/robustness_pictures.h).
#include "eval/robustness_pictures.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cstdio>
#include <stdexcept>

#include "data/corruptions.h"
#include "nn/threads.h"

namespace roadfuse::eval {
namespace {

const cv::Scalar kWhite(255, 255, 255), kBlack(0, 0, 0), kGrey(170, 170, 170);
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;

void centred_text(cv::Mat& image, const std::string& text, cv::Rect box, double scale, const cv::Scalar& colour) {
  int baseline = 0;
  const cv::Size size = cv::getTextSize(text, kFont, scale, 1, &baseline);
  cv::putText(image, text, {box.x + (box.width - size.width) / 2, box.y + (box.height + size.height) / 2},
              kFont, scale, colour, 1, cv::LINE_AA);
}

// Red (<= 50 %) through yellow to green (100 % and more), BGR.
cv::Scalar robustness_colour(double relative) {
  const double t = std::clamp((relative - 0.5) / 0.5, 0.0, 1.0);
  return t < 0.5 ? cv::Scalar(40, 40 + 400 * t, 220) : cv::Scalar(40, 220, 220 - 360 * (t - 0.5));
}

}  // namespace

cv::Mat robustness_heatmap(const nlohmann::json& report, const std::string& view) {
  std::vector<std::string> columns;
  for (const auto& c : report.at("corruptions")) columns.push_back(c.at("name").get<std::string>());
  columns.push_back("mean");
  const auto& models = report.at("models");
  const int label_width = 220, cell_w = 112, cell_h = 36, header = 60;
  cv::Mat image(header + cell_h * static_cast<int>(models.size()) + 10,
                label_width + cell_w * static_cast<int>(columns.size()) + 10, CV_8UC3, kWhite);
  cv::putText(image, "relative robustness (corrupted / clean MaxF, %), " + view + " view", {10, 22}, kFont,
              0.55, kBlack, 1, cv::LINE_AA);
  for (std::size_t c = 0; c < columns.size(); ++c)
    centred_text(image, columns[c], {label_width + cell_w * static_cast<int>(c), 30, cell_w, 28}, 0.38, kBlack);
  for (std::size_t r = 0; r < models.size(); ++r) {
    const auto& m = models[r];
    const int y = header + cell_h * static_cast<int>(r);
    cv::putText(image, m.at("name").get<std::string>(), {10, y + cell_h / 2 + 5}, kFont, 0.45, kBlack, 1,
                cv::LINE_AA);
    for (std::size_t c = 0; c < columns.size(); ++c) {
      nlohmann::json value;
      if (columns[c] == "mean") {
        if (m.contains("mean_relative") && m.at("mean_relative").contains(view)) value = m.at("mean_relative").at(view);
      } else {
        const auto& mc = m.at("corruptions").at(columns[c]);
        if (mc.contains("relative") && mc.at("relative").contains(view)) value = mc.at("relative").at(view);
      }
      const cv::Rect box(label_width + cell_w * static_cast<int>(c), y, cell_w - 2, cell_h - 2);
      if (value.is_null()) {
        cv::rectangle(image, box, kGrey, cv::FILLED);
        centred_text(image, "n/a", box, 0.45, kBlack);
      } else {
        cv::rectangle(image, box, robustness_colour(value.get<double>()), cv::FILLED);
        char text[16];
        std::snprintf(text, sizeof text, "%.1f", 100 * value.get<double>());
        centred_text(image, text, box, 0.45, kBlack);
      }
    }
  }
  return image;
}

cv::Mat corruption_contact_sheet(const std::string& root, const std::string& frame_id,
                                 const data::LidarImageOptions& lidar,
                                 const std::vector<std::string>& corruptions,
                                 const std::vector<int>& severities, uint64_t seed) {
  std::vector<int> columns = {0};
  for (int s : severities)
    if (s != 0) columns.push_back(s);
  const int cell_w = 248, image_h = 75, cell_h = 2 * image_h + 4, label_w = 130, header = 44;
  const int rows = static_cast<int>(corruptions.size()), cols = static_cast<int>(columns.size());
  cv::Mat sheet(header + rows * (cell_h + 6), label_w + cols * (cell_w + 4), CV_8UC3, kWhite);
  cv::putText(sheet, frame_id + ": camera image above ADI, per corruption (rows) and severity (columns)",
              {10, 18}, kFont, 0.5, kBlack, 1, cv::LINE_AA);
  for (int c = 0; c < cols; ++c)
    centred_text(sheet, columns[c] == 0 ? "clean" : "severity " + std::to_string(columns[c]),
                 {label_w + c * (cell_w + 4), 22, cell_w, 20}, 0.45, kBlack);
  std::vector<cv::Mat> cells(static_cast<std::size_t>(rows * cols));
  std::string error;
#pragma omp parallel for schedule(dynamic) num_threads(nn::num_threads())
  for (int k = 0; k < rows * cols; ++k) {
    try {
      const std::string& name = corruptions[static_cast<std::size_t>(k / cols)];
      const int severity = columns[static_cast<std::size_t>(k % cols)];
      const data::CorruptedFrame cf =
          data::load_corrupted_frame(root, "training", frame_id, lidar, name, severity, seed);
      cv::Mat cell(cell_h, cell_w, CV_8UC3, kWhite), camera, adi_bytes, adi_colour;
      cv::resize(cf.frame.rgb, camera, {cell_w, image_h}, 0, 0, cv::INTER_AREA);
      camera.copyTo(cell(cv::Rect(0, 0, cell_w, image_h)));
      const cv::Mat adi = data::normalize_modality("adi", cf.frame.lidar.at("adi"));
      adi.convertTo(adi_bytes, CV_8U, 255.0);
      cv::resize(adi_bytes, adi_bytes, {cell_w, image_h}, 0, 0, cv::INTER_AREA);
      cv::applyColorMap(adi_bytes, adi_colour, cv::COLORMAP_VIRIDIS);
      adi_colour.copyTo(cell(cv::Rect(0, image_h + 4, cell_w, image_h)));
      cells[static_cast<std::size_t>(k)] = cell;
    } catch (const std::exception& e) {
#pragma omp critical
      if (error.empty()) error = e.what();
    }
  }
  if (!error.empty()) throw std::runtime_error(error);
  for (int r = 0; r < rows; ++r) {
    const int y = header + r * (cell_h + 6);
    cv::putText(sheet, corruptions[static_cast<std::size_t>(r)], {6, y + cell_h / 2}, kFont, 0.42, kBlack, 1,
                cv::LINE_AA);
    for (int c = 0; c < cols; ++c)
      cells[static_cast<std::size_t>(r * cols + c)].copyTo(sheet(cv::Rect(label_w + c * (cell_w + 4), y, cell_w, cell_h)));
  }
  return sheet;
}

}  // namespace roadfuse::eval
