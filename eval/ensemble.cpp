#include "eval/ensemble.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace roadfuse::eval {

const std::vector<std::string>& merge_method_names() {
  static const std::vector<std::string> names = {"mean", "weighted", "max", "logit_mean", "vote", "confidence"};
  return names;
}

std::string merge_method_name(MergeMethod method) {
  return merge_method_names().at(static_cast<std::size_t>(method));
}

MergeMethod parse_merge_method(const std::string& name, const std::string& what) {
  const auto& names = merge_method_names();
  const auto it = std::find(names.begin(), names.end(), name);
  if (it != names.end()) return static_cast<MergeMethod>(it - names.begin());
  std::string list;
  for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
  throw std::runtime_error(what + ": unknown merging method \"" + name + "\" (valid: " + list + ")");
}

bool merge_uses_thresholds(MergeMethod method) {
  return method == MergeMethod::Vote || method == MergeMethod::Confidence;
}

double confidence_level(int kernel_size, double alpha) {
  return std::ceil(kernel_size / 2.0) / kernel_size - alpha;
}

void check_merge_options(const MergeOptions& options, std::size_t members) {
  if (members == 0) throw std::runtime_error("ensemble: no member to merge");
  if (options.method == MergeMethod::Weighted) {
    if (options.weights.size() != members)
      throw std::runtime_error("ensemble: weights: " + std::to_string(options.weights.size()) +
                               " given for " + std::to_string(members) + " members");
    for (std::size_t i = 0; i < members; ++i)
      if (!(std::isfinite(options.weights[i]) && options.weights[i] > 0))
        throw std::runtime_error("ensemble: weights[" + std::to_string(i) + "] = " +
                                 std::to_string(options.weights[i]) + ": must be finite and > 0");
    double sum = 0;
    for (double w : options.weights) sum += w;
    if (!std::isfinite(sum))
      throw std::runtime_error("ensemble: weights: their sum is not finite; give weights of a smaller scale");
  }
  if (merge_uses_thresholds(options.method)) {
    if (options.thresholds.size() != members)
      throw std::runtime_error("ensemble: thresholds: " + std::to_string(options.thresholds.size()) +
                               " given for " + std::to_string(members) + " members");
    for (std::size_t i = 0; i < members; ++i)
      if (options.thresholds[i] < 0 || options.thresholds[i] > 255)
        throw std::runtime_error("ensemble: thresholds[" + std::to_string(i) + "] = " +
                                 std::to_string(options.thresholds[i]) + ": must be a byte, 0..255");
  }
  if (options.method == MergeMethod::Confidence) {
    if (options.kernel_size < 1 || options.kernel_size > 255 || options.kernel_size % 2 == 0)
      throw std::runtime_error("ensemble: kernel_size = " + std::to_string(options.kernel_size) +
                               ": must be odd, 1..255");
    const double top = std::ceil(options.kernel_size / 2.0) / options.kernel_size;
    if (!(options.alpha >= 0 && options.alpha <= top))
      throw std::runtime_error("ensemble: alpha = " + std::to_string(options.alpha) +
                               ": must be in [0, ceil(k/2)/k] = [0, " + std::to_string(top) +
                               "] for kernel_size " + std::to_string(options.kernel_size));
  }
}

cv::Mat merge_maps(const std::vector<cv::Mat>& members, const MergeOptions& options,
                   const std::string& what) {
  check_merge_options(options, members.size());
  const cv::Size size = members.front().size();
  for (std::size_t i = 0; i < members.size(); ++i) {
    if (members[i].type() != CV_8U)
      throw std::runtime_error(what + ": member " + std::to_string(i) + ": expected an 8-bit map, got OpenCV type " +
                               std::to_string(members[i].type()));
    if (members[i].size() != size)
      throw std::runtime_error(what + ": member " + std::to_string(i) + " is " + std::to_string(members[i].cols) +
                               "x" + std::to_string(members[i].rows) + ", member 0 is " +
                               std::to_string(size.width) + "x" + std::to_string(size.height));
  }
  const std::size_t n = members.size();
  cv::Mat out(size, CV_32F);
  if (options.method == MergeMethod::Confidence) {
    cv::Mat all(size, CV_32F), any_not_all(size, CV_32F);
    for (int r = 0; r < size.height; ++r) {
      float* a = all.ptr<float>(r);
      float* x = any_not_all.ptr<float>(r);
      for (int c = 0; c < size.width; ++c) {
        std::size_t on = 0;
        for (std::size_t i = 0; i < n; ++i) on += members[i].ptr<uint8_t>(r)[c] >= options.thresholds[i];
        a[c] = on == n ? 1.0f : 0.0f;
        x[c] = on > 0 && on < n ? 1.0f : 0.0f;
      }
    }
    // Unnormalised: the counts are whole numbers in float, so a full window divides to exactly 1.
    cv::Mat counts;
    const int k = options.kernel_size;
    cv::boxFilter(all, counts, CV_32F, cv::Size(k, k), cv::Point(-1, -1), false, cv::BORDER_REPLICATE);
    const double level = confidence_level(k, options.alpha);
    const double area = static_cast<double>(k) * k;
    for (int r = 0; r < size.height; ++r) {
      const float* cnt = counts.ptr<float>(r);
      const float* x = any_not_all.ptr<float>(r);
      float* o = out.ptr<float>(r);
      for (int c = 0; c < size.width; ++c)
        o[c] = static_cast<float>(std::min(1.0, cnt[c] / area + level * x[c]));
    }
    return out;
  }
  double weight_sum = 0;
  for (double w : options.weights) weight_sum += w;
  constexpr double kLo = 0.25 / 255, kHi = 1 - 0.25 / 255;
  for (int r = 0; r < size.height; ++r) {
    float* o = out.ptr<float>(r);
    for (int c = 0; c < size.width; ++c) {
      double v = 0;
      switch (options.method) {
        case MergeMethod::Mean:
          for (std::size_t i = 0; i < n; ++i) v += members[i].ptr<uint8_t>(r)[c];
          v /= 255.0 * static_cast<double>(n);
          break;
        case MergeMethod::Weighted:
          for (std::size_t i = 0; i < n; ++i) v += options.weights[i] * members[i].ptr<uint8_t>(r)[c];
          v /= 255.0 * weight_sum;
          break;
        case MergeMethod::Max:
          for (std::size_t i = 0; i < n; ++i) v = std::max<double>(v, members[i].ptr<uint8_t>(r)[c]);
          v /= 255.0;
          break;
        case MergeMethod::LogitMean: {
          for (std::size_t i = 0; i < n; ++i) {
            const double p = std::clamp(members[i].ptr<uint8_t>(r)[c] / 255.0, kLo, kHi);
            v += std::log(p / (1 - p));
          }
          v = 1 / (1 + std::exp(-v / static_cast<double>(n)));
          break;
        }
        case MergeMethod::Vote:
          for (std::size_t i = 0; i < n; ++i) v += members[i].ptr<uint8_t>(r)[c] >= options.thresholds[i];
          v /= static_cast<double>(n);
          break;
        case MergeMethod::Confidence:
          break;  // above
      }
      o[c] = static_cast<float>(v);
    }
  }
  return out;
}

ConfidenceIndices confidence_indices(const cv::Mat& confidence) {
  if (confidence.type() != CV_32F) throw std::runtime_error("confidence_indices: expected a CV_32F map");
  ConfidenceIndices out;
  double sum = 0;
  for (int r = 0; r < confidence.rows; ++r) {
    const float* p = confidence.ptr<float>(r);
    for (int c = 0; c < confidence.cols; ++c) {
      if (p[c] > 0) {
        ++out.support;
        sum += p[c];
      }
      if (p[c] >= 1) ++out.full;
    }
  }
  if (out.support > 0) {
    out.i1 = sum / static_cast<double>(out.support);
    out.i2 = static_cast<double>(out.full) / static_cast<double>(out.support);
  }
  return out;
}

}  // namespace roadfuse::eval
