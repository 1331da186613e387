#include "eval/metrics.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <stdexcept>

namespace roadfuse::eval {

namespace {

std::string size_text(const cv::Mat& m) {
  return std::to_string(m.cols) + "x" + std::to_string(m.rows);
}

void check_mask(const cv::Mat& mask, const cv::Mat& probability, const std::string& what,
                const char* name) {
  if (mask.empty()) throw std::runtime_error(what + ": " + name + " mask is empty");
  if (mask.type() != CV_8U)
    throw std::runtime_error(what + ": " + name + " mask: expected CV_8U (one channel of bytes)");
  if (mask.size() != probability.size())
    throw std::runtime_error(what + ": " + name + " mask is " + size_text(mask) +
                             " but the probability map is " + size_text(probability));
}

// The devkit's calcEvalMeasures works in float32 without epsilons; we keep that arithmetic and
// only replace its 0/0 by 0.
double ratio_f32(int64_t numerator, int64_t denominator) {
  if (denominator == 0) return 0.0;
  return static_cast<double>(static_cast<float>(numerator) / static_cast<float>(denominator));
}

}  // namespace

uint8_t probability_to_byte(float probability) {
  if (std::isnan(probability)) throw std::runtime_error("probability is NaN");
  float clamped = std::clamp(probability, 0.0f, 1.0f);
  return static_cast<uint8_t>(std::floor(clamped * 255.0f + 0.5f));
}

cv::Mat quantise_probability(const cv::Mat& probability, const std::string& what) {
  if (probability.empty()) throw std::runtime_error(what + ": probability map is empty");
  if (probability.type() == CV_8U) return probability;
  if (probability.type() != CV_32F)
    throw std::runtime_error(what +
                             ": probability map: expected CV_8U bytes or CV_32F in [0, 1], got "
                             "type " + std::to_string(probability.type()));
  cv::Mat bytes(probability.size(), CV_8U);
  for (int r = 0; r < probability.rows; ++r) {
    const float* in = probability.ptr<float>(r);
    uint8_t* out = bytes.ptr<uint8_t>(r);
    for (int c = 0; c < probability.cols; ++c) {
      if (std::isnan(in[c]))
        throw std::runtime_error(what + ": probability map is NaN at row " + std::to_string(r) +
                                 ", column " + std::to_string(c));
      out[c] = probability_to_byte(in[c]);
    }
  }
  return bytes;
}

int64_t RoadHistogram::positives() const {
  int64_t n = 0;
  for (int64_t v : road) n += v;
  return n;
}

int64_t RoadHistogram::negatives() const {
  int64_t n = 0;
  for (int64_t v : non_road) n += v;
  return n;
}

RoadHistogram& RoadHistogram::operator+=(const RoadHistogram& other) {
  for (int b = 0; b < kThresholdCount; ++b) {
    road[b] += other.road[b];
    non_road[b] += other.non_road[b];
  }
  return *this;
}

RoadHistogram road_histogram(const cv::Mat& probability, const cv::Mat& road, const cv::Mat& valid,
                             const std::string& what) {
  cv::Mat bytes = quantise_probability(probability, what);
  check_mask(road, bytes, what, "road");
  check_mask(valid, bytes, what, "valid");
  // Branch-free: bin (road ? 256 : 0) + byte, counting 1 for valid pixels and 0 otherwise.
  std::array<int64_t, 2 * kThresholdCount> counts{};
  for (int r = 0; r < bytes.rows; ++r) {
    const uint8_t* p = bytes.ptr<uint8_t>(r);
    const uint8_t* g = road.ptr<uint8_t>(r);
    const uint8_t* v = valid.ptr<uint8_t>(r);
    for (int c = 0; c < bytes.cols; ++c)
      counts[(g[c] != 0) * kThresholdCount + p[c]] += (v[c] != 0);
  }
  RoadHistogram h;
  for (int b = 0; b < kThresholdCount; ++b) {
    h.non_road[b] = counts[b];
    h.road[b] = counts[kThresholdCount + b];
  }
  return h;
}

RoadMetrics metrics_from_histogram(const RoadHistogram& histogram, PrCurve* curve) {
  RoadMetrics m;
  m.positives = histogram.positives();
  m.negatives = histogram.negatives();

  // TP(k), FP(k): pixels with byte >= k, by a running sum from the top.
  std::array<int64_t, kThresholdCount> tp{}, fp{};
  int64_t tp_run = 0, fp_run = 0;
  for (int k = kThresholdCount - 1; k >= 0; --k) {
    tp_run += histogram.road[k];
    fp_run += histogram.non_road[k];
    tp[k] = tp_run;
    fp[k] = fp_run;
  }

  PrCurve pr;
  std::array<double, kThresholdCount> f{};
  for (int k = 0; k < kThresholdCount; ++k) {
    double tpk = static_cast<double>(tp[k]);
    pr.precision[k] = tpk / (tpk + static_cast<double>(fp[k]) + 1e-10);
    pr.recall[k] = m.positives > 0 ? tpk / static_cast<double>(m.positives) : 0.0;
    double p = pr.precision[k], r = pr.recall[k];
    f[k] = 2.0 * (p * r) / (p + r + 1e-10);
  }

  int best = 0;  // first k on ties, as numpy's argmax
  for (int k = 1; k < kThresholdCount; ++k)
    if (f[k] > f[best]) best = k;
  m.maxf = f[best];
  m.threshold_byte = best;
  m.threshold = static_cast<double>(best) / 255.0;

  double ap = 0.0;
  for (int i = 0; i <= 10; ++i) {
    double level = static_cast<double>(i) * 0.1;  // numpy.arange(0, 1.1, 0.1)[i]
    double best_precision = 0.0;
    for (int k = 0; k < kThresholdCount; ++k)
      if (pr.recall[k] >= level) best_precision = std::max(best_precision, pr.precision[k]);
    ap += best_precision;
  }
  m.ap = ap / 11.0;

  m.tp = tp[best];
  m.fp = fp[best];
  m.fn = m.positives - m.tp;
  m.tn = m.negatives - m.fp;
  m.precision = ratio_f32(m.tp, m.tp + m.fp);
  m.recall = ratio_f32(m.tp, m.positives);
  m.fpr = ratio_f32(m.fp, m.negatives);
  m.fnr = ratio_f32(m.fn, m.positives);
  m.iou = ratio_f32(m.tp, m.tp + m.fp + m.fn);
  if (curve) *curve = pr;
  return m;
}

void RoadEvaluator::add(const cv::Mat& probability, const cv::Mat& road, const cv::Mat& valid,
                        const std::string& category, const std::string& what) {
  add_histogram(road_histogram(probability, road, valid, what), category);
}

void RoadEvaluator::add_histogram(const RoadHistogram& histogram, const std::string& category) {
  if (category.empty()) throw std::runtime_error("RoadEvaluator: empty category name");
  if (category == kAll)
    throw std::runtime_error("RoadEvaluator: category name 'all' is reserved for the pool");
  histograms_[category] += histogram;
  histograms_[kAll] += histogram;
  ++frames_[category];
  ++frames_[kAll];
}

void RoadEvaluator::merge(const RoadEvaluator& other) {
  for (const auto& [name, h] : other.histograms_) histograms_[name] += h;
  for (const auto& [name, n] : other.frames_) frames_[name] += n;
}

std::vector<std::string> ordered_categories(std::vector<std::string> names) {
  auto rank = [](const std::string& n) {
    if (n == "um") return 0;
    if (n == "umm") return 1;
    if (n == "uu") return 2;
    if (n == RoadEvaluator::kAll) return 4;
    return 3;
  };
  std::sort(names.begin(), names.end(), [&](const std::string& a, const std::string& b) {
    if (rank(a) != rank(b)) return rank(a) < rank(b);
    return a < b;
  });
  names.erase(std::unique(names.begin(), names.end()), names.end());
  return names;
}

std::vector<std::string> RoadEvaluator::categories() const {
  std::vector<std::string> names;
  for (const auto& [name, h] : histograms_) names.push_back(name);
  return ordered_categories(std::move(names));
}

const RoadHistogram& RoadEvaluator::histogram(const std::string& category) const {
  auto it = histograms_.find(category);
  if (it == histograms_.end())
    throw std::runtime_error("RoadEvaluator: no image of category '" + category + "' was added");
  return it->second;
}

RoadMetrics RoadEvaluator::metrics(const std::string& category) const {
  RoadMetrics m = metrics_from_histogram(histogram(category));
  m.frames = frames_.at(category);
  return m;
}

PrCurve RoadEvaluator::curve(const std::string& category) const {
  PrCurve c;
  metrics_from_histogram(histogram(category), &c);
  return c;
}

std::map<std::string, RoadMetrics> RoadEvaluator::all_metrics() const {
  std::map<std::string, RoadMetrics> out;
  for (const auto& name : categories()) out[name] = metrics(name);
  return out;
}

}  // namespace roadfuse::eval
