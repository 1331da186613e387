#include "eval/pictures.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "eval/format.h"

#include "nn/atomic_file.h"

namespace roadfuse::eval {

namespace {

// BGR
const cv::Vec3b kGreen(0, 255, 0), kBlue(255, 0, 0), kRed(0, 0, 255);

// Distinct curve colours (BGR), cycled.
const cv::Scalar kPalette[] = {
    {180, 119, 31}, {14, 127, 255}, {44, 160, 44}, {40, 39, 214},
    {189, 103, 148}, {75, 86, 140}, {194, 119, 227}, {127, 127, 127},
};

cv::Vec3b blend(const cv::Vec3b& base, const cv::Vec3b& colour, double alpha) {
  cv::Vec3b out;
  for (int c = 0; c < 3; ++c)
    out[c] = cv::saturate_cast<uint8_t>((1.0 - alpha) * base[c] + alpha * colour[c]);
  return out;
}


}  // namespace

cv::Mat overlay_outcome(const cv::Mat& image, const cv::Mat& probability, const cv::Mat& road,
                        const cv::Mat& valid, int threshold_byte, double alpha,
                        const std::string& what) {
  if (image.empty()) throw std::runtime_error(what + ": empty image for the overlay");
  if (threshold_byte < 0 || threshold_byte > 255)
    throw std::runtime_error(what + ": overlay threshold must be a byte 0..255, got " +
                             std::to_string(threshold_byte));
  cv::Mat bgr;
  if (image.type() == CV_8UC3)
    bgr = image.clone();
  else if (image.type() == CV_8U)
    cv::cvtColor(image, bgr, cv::COLOR_GRAY2BGR);
  else
    throw std::runtime_error(what + ": overlay image: expected CV_8UC3 BGR or CV_8U grey");
  cv::Mat bytes = quantise_probability(probability, what);
  for (const cv::Mat* m : std::initializer_list<const cv::Mat*>{&bytes, &road, &valid})
    if (m->size() != bgr.size() || m->type() != CV_8U)
      throw std::runtime_error(what + ": overlay: probability, road and valid must be CV_8U of "
                               "the image's size " + std::to_string(bgr.cols) + "x" +
                               std::to_string(bgr.rows));
  for (int r = 0; r < bgr.rows; ++r) {
    cv::Vec3b* px = bgr.ptr<cv::Vec3b>(r);
    const uint8_t* p = bytes.ptr<uint8_t>(r);
    const uint8_t* g = road.ptr<uint8_t>(r);
    const uint8_t* v = valid.ptr<uint8_t>(r);
    for (int c = 0; c < bgr.cols; ++c) {
      if (!v[c]) continue;
      const bool predicted = p[c] >= threshold_byte;
      if (predicted && g[c])
        px[c] = blend(px[c], kGreen, alpha);
      else if (predicted)
        px[c] = blend(px[c], kBlue, alpha);
      else if (g[c])
        px[c] = blend(px[c], kRed, alpha);
    }
  }
  return bgr;
}

std::vector<int> real_curve_points(const PrCurve& curve) {
  std::vector<int> out;
  for (int k = kThresholdCount - 1; k >= 0; --k) {
    // Above every probability the model gave nothing is predicted: precision 0 at recall 0 is
    // no operating point, only the devkit's epsilon.
    if (out.empty() && curve.recall[k] == 0.0 && curve.precision[k] == 0.0) continue;
    out.push_back(k);
  }
  return out;
}

cv::Mat pr_curve_image(const std::vector<PrSeries>& series, const std::string& title, int width,
                       int height) {
  if (width < 400 || height < 150)
    throw std::runtime_error("pr_curve_image: at least 400x150 pixels, got " +
                             std::to_string(width) + "x" + std::to_string(height));
  cv::Mat img(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  // The legend sits right of the plot, where it hides no curve.
  const int legend_w = std::min(250, width / 3);
  const int left = 70, right = 20 + legend_w, top = title.empty() ? 20 : 45, bottom = 60;
  const int plot_w = width - left - right, plot_h = height - top - bottom;
  auto to_px = [&](double recall, double precision) {
    return cv::Point(left + static_cast<int>(std::lround(recall * plot_w)),
                     top + static_cast<int>(std::lround((1.0 - precision) * plot_h)));
  };
  const auto font = cv::FONT_HERSHEY_SIMPLEX;
  const cv::Scalar black(0, 0, 0), grid(225, 225, 225);

  for (int i = 0; i <= 10; ++i) {
    const double t = i / 10.0;
    cv::line(img, to_px(t, 0), to_px(t, 1), grid, 1);
    cv::line(img, to_px(0, t), to_px(1, t), grid, 1);
    char label[8];
    std::snprintf(label, sizeof label, "%.1f", t);
    cv::Point x_tick = to_px(t, 0), y_tick = to_px(0, t);
    cv::line(img, x_tick, x_tick + cv::Point(0, 5), black, 1);
    cv::line(img, y_tick, y_tick - cv::Point(5, 0), black, 1);
    cv::putText(img, label, x_tick + cv::Point(-12, 22), font, 0.45, black, 1, cv::LINE_AA);
    cv::putText(img, label, y_tick + cv::Point(-38, 5), font, 0.45, black, 1, cv::LINE_AA);
  }
  cv::rectangle(img, to_px(0, 1), to_px(1, 0), black, 1);
  cv::putText(img, "Recall", cv::Point(left + plot_w / 2 - 30, height - 15), font, 0.6, black, 1,
              cv::LINE_AA);
  // A vertical "Precision": draw horizontally on a strip and rotate it.
  {
    cv::Mat strip(30, 120, CV_8UC3, cv::Scalar(255, 255, 255));
    cv::putText(strip, "Precision", cv::Point(5, 21), font, 0.6, black, 1, cv::LINE_AA);
    cv::Mat rotated;
    cv::rotate(strip, rotated, cv::ROTATE_90_COUNTERCLOCKWISE);
    const int y0 = std::clamp(top + plot_h / 2 - rotated.rows / 2, 0, height - rotated.rows);
    rotated.copyTo(img(cv::Rect(0, y0, rotated.cols, rotated.rows)));
  }
  if (!title.empty())
    cv::putText(img, title, cv::Point(left, 28), font, 0.65, black, 1, cv::LINE_AA);

  for (size_t s = 0; s < series.size(); ++s) {
    const auto& one = series[s];
    const cv::Scalar colour = kPalette[s % (sizeof kPalette / sizeof kPalette[0])];
    // Thresholds from high to low trace recall upwards.
    std::vector<cv::Point> points;
    for (int k : real_curve_points(one.curve))
      points.push_back(to_px(one.curve.recall[k], one.curve.precision[k]));
    if (!points.empty()) cv::polylines(img, points, false, colour, 2, cv::LINE_AA);
    const int best = one.metrics.threshold_byte;
    cv::Point mark = to_px(one.curve.recall[best], one.curve.precision[best]);
    cv::circle(img, mark, 6, colour, 2, cv::LINE_AA);
    cv::drawMarker(img, mark, colour, cv::MARKER_CROSS, 8, 1, cv::LINE_AA);
    // Legend, right of the plot: the label on one line, its scores below.
    const int x = left + plot_w + 14, y = top + 14 + 40 * static_cast<int>(s);
    cv::line(img, cv::Point(x, y - 5), cv::Point(x + 24, y - 5), colour, 2, cv::LINE_AA);
    cv::putText(img, one.label, cv::Point(x + 30, y), font, 0.5, black, 1, cv::LINE_AA);
    cv::putText(img, "MaxF " + percent_text(one.metrics.maxf) + "  AP " + percent_text(one.metrics.ap),
                cv::Point(x + 30, y + 17), font, 0.45, black, 1, cv::LINE_AA);
  }
  return img;
}

cv::Mat with_outcome_key(const cv::Mat& overlay) {
  if (overlay.empty() || overlay.type() != CV_8UC3)
    throw std::invalid_argument("with_outcome_key: expected a CV_8UC3 overlay");
  const int strip_h = 26;
  cv::Mat out(overlay.rows + strip_h, overlay.cols, CV_8UC3, cv::Scalar(255, 255, 255));
  overlay.copyTo(out(cv::Rect(0, 0, overlay.cols, overlay.rows)));
  struct Entry {
    cv::Vec3b colour;
    const char* text;
  };
  const Entry entries[] = {{kGreen, "road found (TP)"}, {kBlue, "false road (FP)"}, {kRed, "road missed (FN)"}};
  // The font shrinks (down to 0.3) until the three entries fit the width.
  auto width_at = [&](double s) {
    int total = 6;
    for (const Entry& e : entries) {
      int baseline = 0;
      total += 16 + cv::getTextSize(e.text, cv::FONT_HERSHEY_SIMPLEX, s, 1, &baseline).width + 14;
    }
    return total;
  };
  double scale = 0.5;
  while (scale > 0.3 && width_at(scale) > overlay.cols) scale -= 0.02;
  int x = 6;
  const int y = overlay.rows + strip_h / 2;
  for (const Entry& e : entries) {
    const cv::Scalar colour(e.colour[0], e.colour[1], e.colour[2]);
    cv::rectangle(out, cv::Rect(x, y - 6, 12, 12), colour, cv::FILLED);
    int baseline = 0;
    const cv::Size size = cv::getTextSize(e.text, cv::FONT_HERSHEY_SIMPLEX, scale, 1, &baseline);
    cv::putText(out, e.text, cv::Point(x + 16, y + size.height / 2), cv::FONT_HERSHEY_SIMPLEX, scale,
                cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    x += 16 + size.width + 14;
  }
  return out;
}

std::vector<PrSeries> pr_series_by_category(const RoadEvaluator& evaluator) {
  std::vector<PrSeries> out;
  for (const auto& name : evaluator.categories())
    out.push_back({name, evaluator.curve(name), evaluator.metrics(name)});
  return out;
}

void write_png_atomic(const std::string& path, const cv::Mat& image) {
  std::vector<uint8_t> buffer;
  if (image.empty() || !cv::imencode(".png", image, buffer))
    throw std::runtime_error(path + ": cannot encode the image as PNG");
  nn::write_file_atomic(path, std::string_view(reinterpret_cast<const char*>(buffer.data()),
                                               buffer.size()));
}

cv::Mat gate_picture(const cv::Mat& image, const std::vector<cv::Mat>& weights,
                     const std::vector<std::string>& names) {
  if (image.empty() || image.type() != CV_8UC3)
    throw std::invalid_argument("gate_picture: expected a CV_8UC3 camera image");
  if (weights.empty() || weights.size() != names.size())
    throw std::invalid_argument("gate_picture: expected one name per weight map, got " +
                                std::to_string(weights.size()) + " maps and " +
                                std::to_string(names.size()) + " names");
  cv::Mat grey, grey_bgr;
  cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  cv::cvtColor(grey, grey_bgr, cv::COLOR_GRAY2BGR);
  std::vector<cv::Mat> panels;
  for (std::size_t s = 0; s < weights.size(); ++s) {
    if (weights[s].empty() || weights[s].type() != CV_32F)
      throw std::invalid_argument("gate_picture: weight map of \"" + names[s] + "\" must be CV_32F");
    cv::Mat full, bytes, heat, panel;
    cv::resize(weights[s], full, image.size(), 0, 0, cv::INTER_LINEAR);
    full = cv::min(cv::max(full, 0.0), 1.0);
    full.convertTo(bytes, CV_8U, 255.0);
    cv::applyColorMap(bytes, heat, cv::COLORMAP_JET);
    cv::addWeighted(grey_bgr, 0.45, heat, 0.55, 0.0, panel);
    char label[160];
    std::snprintf(label, sizeof label, "weight of %s (mean %.2f; blue 0, red 1)", names[s].c_str(),
                  cv::mean(full)[0]);
    const cv::Point at(8, 22);
    cv::putText(panel, label, at, cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 0, 0), 3, cv::LINE_AA);
    cv::putText(panel, label, at, cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(255, 255, 255), 1,
                cv::LINE_AA);
    panels.push_back(panel);
  }
  cv::Mat out;
  cv::vconcat(panels, out);
  return out;
}

}  // namespace roadfuse::eval
