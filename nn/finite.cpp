#include "nn/finite.h"

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

namespace roadfuse::nn {

namespace {

std::string describe(const std::string& name, const float* data, int64_t n) {
  const std::string bad = non_finite_value(data, n);
  return bad.empty() ? "" : "'" + name + "' holds " + bad;
}

std::string describe(const std::string& name, const Tensor& t) {
  return t.defined() ? describe(name, t.data(), t.numel()) : "";
}

}  // namespace

std::string non_finite_value(const float* data, int64_t n) {
  // Eigen's vectorised allFinite over blocks; the scalar search only runs on a bad block.
  constexpr int64_t kBlock = 1 << 14;
  for (int64_t begin = 0; begin < n; begin += kBlock) {
    const int64_t len = std::min(kBlock, n - begin);
    if (Eigen::Map<const Eigen::ArrayXf>(data + begin, len).allFinite()) continue;
    for (int64_t i = begin; i < begin + len; ++i) {
      const float v = data[i];
      if (std::isfinite(v)) continue;
      return std::string(std::isnan(v) ? "NaN" : v > 0 ? "+inf" : "-inf") + " at index " +
             std::to_string(i);
    }
  }
  return "";
}

std::string first_non_finite(const NamedTensors& tensors) {
  for (const auto& [name, t] : tensors)
    if (std::string d = describe(name, t); !d.empty()) return d;
  return "";
}

std::string first_non_finite_gradient(const NamedTensors& params) {
  for (const auto& [name, p] : params)
    if (p.has_grad())
      if (std::string d = describe(name, p.grad(), p.numel()); !d.empty()) return d;
  return "";
}

std::string first_non_finite(const std::map<std::string, Tensor>& tensors) {
  for (const auto& [name, t] : tensors)
    if (std::string d = describe(name, t); !d.empty()) return d;
  return "";
}

namespace {

bool has_suffix(const std::string& s, const char* suffix) {
  const std::size_t n = std::char_traits<char>::length(suffix);
  return s.size() >= n && s.compare(s.size() - n, n, suffix) == 0;
}

std::string number(float v) {
  char text[32];
  std::snprintf(text, sizeof text, "%.9g", static_cast<double>(v));
  return text;
}

}  // namespace

std::string first_impossible_value(const std::map<std::string, Tensor>& tensors) {
  for (const auto& [name, t] : tensors) {
    if (!t.defined()) continue;
    const bool variance = has_suffix(name, ".running_var") || has_suffix(name, ".exp_avg_sq");
    const bool counter = has_suffix(name, ".num_batches_tracked");
    if (!variance && !counter) continue;
    const float* data = t.data();
    for (int64_t i = 0; i < t.numel(); ++i) {
      const float v = data[i];
      if (v >= 0.0f && (!counter || v == std::floor(v))) continue;
      return "'" + name + "' holds " + number(v) + " at index " + std::to_string(i) +
             (variance ? " (a variance is never negative)" : " (a counter is a whole number >= 0)");
    }
  }
  return "";
}

}  // namespace roadfuse::nn
