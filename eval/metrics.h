#pragma once
// Pixel metrics exactly as the KITTI road devkit (devkit_road/python/helper.py, evaluateRoad.py).
//
// What the devkit does, and so what we do:
// - It reads the 8-bit probability PNG and divides by 255 in float32; the thresholds are k/255.0
//   (float64) for k = 0..255, and a pixel counts as road at threshold k when its value >= k/255.
//   float32(b/255) never rounds below float64(b/255) and stays below (b+1)/255 for any byte b
//   (checked in tests/test_eval_metrics.cpp), so this is exactly "byte >= k".
// - Only valid pixels (GT red > 0) count; road is GT blue > 0. Invalid pixels count nowhere.
// - TP/FP/FN/TN are pooled over all images of a category (micro-average), and over all images
//   for "all".
// - precision(k) = TP/(TP+FP+1e-10), recall(k) = TP/positives,
//   F(k) = 2*(P*R)/(P+R+1e-10), MaxF = F at the first k that maximises it.
// - AP = mean over the 11 levels r = i*0.1 (i = 0..10, as numpy.arange(0, 1.1, 0.1)) of the
//   largest precision at recall >= r.
// - PRE, REC, FPR, FNR and IoU (the devkit's "Q") at the MaxF threshold are computed like the
//   devkit's calcEvalMeasures: in float32, without epsilons.
// Where the devkit would divide by zero (no positives, no negatives, no valid pixel) we report 0
// instead of NaN/inf, so every metric is defined.
#include <opencv2/core.hpp>

#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace roadfuse::eval {

inline constexpr int kThresholdCount = 256;

// Quantises a probability like an 8-bit PNG writer would: round(clamp(p, 0, 1) * 255), halves
// rounded up. NaN is an error (throws).
uint8_t probability_to_byte(float probability);

// CV_8U is returned as is (a shallow copy); CV_32F in [0, 1] is quantised with
// probability_to_byte. Single channel only. `what` names the map in error messages.
cv::Mat quantise_probability(const cv::Mat& probability, const std::string& what);

// Counts of valid pixels per probability byte, split by the ground truth.
struct RoadHistogram {
  std::array<int64_t, kThresholdCount> road{};      // valid road pixels with byte b
  std::array<int64_t, kThresholdCount> non_road{};  // valid non-road pixels with byte b

  int64_t positives() const;
  int64_t negatives() const;
  RoadHistogram& operator+=(const RoadHistogram& other);
};

// Histogram of one image. probability: CV_8U bytes or CV_32F in [0, 1]; road, valid: CV_8U,
// nonzero = true, same size. `what` (e.g. the frame id) names the image in error messages.
RoadHistogram road_histogram(const cv::Mat& probability, const cv::Mat& road, const cv::Mat& valid,
                             const std::string& what);

struct RoadMetrics {
  double maxf = 0, ap = 0, precision = 0, recall = 0, fpr = 0, fnr = 0, iou = 0;
  double threshold = 0;  // k/255 of the MaxF operating point
  int threshold_byte = 0;  // k
  int64_t tp = 0, fp = 0, fn = 0, tn = 0;  // at the MaxF threshold
  int64_t positives = 0, negatives = 0;     // valid road / non-road pixels
  int64_t frames = 0;                       // images pooled (set by RoadEvaluator)
};

// Precision and recall at every threshold k/255, as the devkit's curves.
struct PrCurve {
  std::array<double, kThresholdCount> precision{};
  std::array<double, kThresholdCount> recall{};
};

RoadMetrics metrics_from_histogram(const RoadHistogram& histogram, PrCurve* curve = nullptr);

// Pools images per category and overall. add() is O(pixels). Categories are free-form names
// ("um", "umm", "uu" for KITTI); "all" is reserved for the pool of everything.
class RoadEvaluator {
 public:
  static constexpr const char* kAll = "all";

  void add(const cv::Mat& probability, const cv::Mat& road, const cv::Mat& valid,
           const std::string& category, const std::string& what = "image");
  void add_histogram(const RoadHistogram& histogram, const std::string& category);
  // Adds another evaluator's pools (e.g. from another thread): the sums do not depend on order.
  void merge(const RoadEvaluator& other);

  bool empty() const { return frames_.empty(); }
  // Categories seen, KITTI order first ("um", "umm", "uu", then others sorted), then "all".
  std::vector<std::string> categories() const;
  RoadMetrics metrics(const std::string& category) const;  // throws for an unseen category
  PrCurve curve(const std::string& category) const;
  std::map<std::string, RoadMetrics> all_metrics() const;  // every category and "all"
  const RoadHistogram& histogram(const std::string& category) const;

 private:
  std::map<std::string, RoadHistogram> histograms_;  // per category, plus "all"
  std::map<std::string, int64_t> frames_;
};

// "um", "umm", "uu" first, other names sorted, "all" last.
std::vector<std::string> ordered_categories(std::vector<std::string> names);

}  // namespace roadfuse::eval
