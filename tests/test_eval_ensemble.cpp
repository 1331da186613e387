// Merging confidence maps (eval/ensemble.h): every method on hand-built maps, the confidence
// method's AND / non-intersection / box-filter arithmetic and its indices against values worked
// out by hand, one member and identical members, and bad options.
#include <catch2/catch.hpp>
#include <opencv2/core.hpp>

#include <cmath>
#include <vector>

#include "eval/ensemble.h"
#include "eval/metrics.h"

using namespace roadfuse::eval;

namespace {

cv::Mat row_of(std::vector<uchar> v) { return cv::Mat(1, static_cast<int>(v.size()), CV_8U, v.data()).clone(); }

MergeOptions with(MergeMethod m) {
  MergeOptions o;
  o.method = m;
  return o;
}

}  // namespace

TEST_CASE("ensemble: each pointwise method on two hand-built members", "[eval][ensemble]") {
  // Probabilities a = 0, 0.2, 0.8, 1 and b = 1, 0.4, 0.4, 1.
  const std::vector<cv::Mat> m = {row_of({0, 51, 204, 255}), row_of({255, 102, 102, 255})};

  const cv::Mat mean = merge_maps(m, with(MergeMethod::Mean), "t");
  CHECK(mean.at<float>(0) == Approx(0.5));
  CHECK(mean.at<float>(1) == Approx(0.3));
  CHECK(mean.at<float>(2) == Approx(0.6));
  CHECK(mean.at<float>(3) == Approx(1.0));

  MergeOptions w = with(MergeMethod::Weighted);
  w.weights = {1, 3};
  const cv::Mat weighted = merge_maps(m, w, "t");
  CHECK(weighted.at<float>(0) == Approx(0.75));           // (0 + 3) / 4
  CHECK(weighted.at<float>(1) == Approx((0.2 + 1.2) / 4));
  CHECK(weighted.at<float>(2) == Approx((0.8 + 1.2) / 4));

  const cv::Mat max = merge_maps(m, with(MergeMethod::Max), "t");
  CHECK(max.at<float>(0) == Approx(1.0));
  CHECK(max.at<float>(1) == Approx(0.4));
  CHECK(max.at<float>(2) == Approx(0.8));

  // The mean of logits is the geometric mean of the odds: p = g / (1 + g), g = sqrt(o_a o_b).
  const cv::Mat logit = merge_maps(m, with(MergeMethod::LogitMean), "t");
  const double g1 = std::sqrt((0.2 / 0.8) * (0.4 / 0.6)), g2 = std::sqrt((0.8 / 0.2) * (0.4 / 0.6));
  CHECK(logit.at<float>(1) == Approx(g1 / (1 + g1)).epsilon(1e-6));
  CHECK(logit.at<float>(2) == Approx(g2 / (1 + g2)).epsilon(1e-6));
  CHECK(logit.at<float>(0) == Approx(0.5));  // 0 and 1, clamped symmetrically: even odds
  CHECK(probability_to_byte(logit.at<float>(3)) == 255);

  // Vote: a calls road from 128, b from 100: a says 0, 0, 1, 1 and b 1, 1, 1, 1.
  MergeOptions v = with(MergeMethod::Vote);
  v.thresholds = {128, 100};
  const cv::Mat vote = merge_maps(m, v, "t");
  CHECK(vote.at<float>(0) == 0.5f);
  CHECK(vote.at<float>(1) == 0.5f);
  CHECK(vote.at<float>(2) == 1.0f);
  CHECK(vote.at<float>(3) == 1.0f);
}

TEST_CASE("ensemble: the confidence method's AND, non-intersection and box filter by hand", "[eval][ensemble]") {
  // 5 rows x 7 columns; member A is road in columns 0-3, member B in columns 1-5 (255 = road).
  cv::Mat a(5, 7, CV_8U, cv::Scalar(0)), b(5, 7, CV_8U, cv::Scalar(0));
  a.colRange(0, 4).setTo(255);
  b.colRange(1, 6).setTo(255);
  MergeOptions o = with(MergeMethod::Confidence);
  o.thresholds = {128, 128};
  o.kernel_size = 3;
  o.alpha = 0.1;
  const double level = 2.0 / 3.0 - 0.1;  // ceil(3/2)/3 - alpha
  CHECK(confidence_level(3, 0.1) == Approx(level));
  const cv::Mat c = merge_maps({a, b}, o, "t");
  // Intersection: columns 1-3; non-intersection: 0, 4, 5; nothing: 6. Every row is the same, so
  // the 3x3 mean is the mean of three columns (borders replicated: column -1 is column 0).
  const std::vector<double> expected = {
      1.0 / 3 + level,  // (0 + 0 + 1) / 3, non-intersection
      2.0 / 3,          // (0 + 1 + 1) / 3
      1.0,              // (1 + 1 + 1) / 3
      2.0 / 3,          // (1 + 1 + 0) / 3
      1.0 / 3 + level,  // (1 + 0 + 0) / 3, non-intersection
      level,            // (0 + 0 + 0) / 3, non-intersection
      0.0};
  for (int r = 0; r < 5; ++r)
    for (int col = 0; col < 7; ++col) {
      INFO("row " << r << " column " << col);
      CHECK(c.at<float>(r, col) == Approx(expected[static_cast<std::size_t>(col)]).margin(1e-6));
    }
  // I1 = sum C / sum ceil(C): the support is columns 0-5; I2 = sum floor(C) / sum ceil(C): column 2.
  const ConfidenceIndices idx = confidence_indices(c);
  CHECK(idx.support == 30);
  CHECK(idx.full == 5);
  CHECK(idx.i1 == Approx((2 * (1.0 / 3 + level) + 2 * (2.0 / 3) + 1.0 + level) / 6).margin(1e-6));
  CHECK(idx.i2 == Approx(1.0 / 6));

  // Two members that agree everywhere: the replicated border keeps the whole image at 1 (a zero
  // border would drop the edges to 2/3), and nothing is added, so I1 = I2 = 1.
  const cv::Mat full(5, 7, CV_8U, cv::Scalar(255));
  const cv::Mat agree = merge_maps({full, full}, o, "t");
  double lo = 0, hi = 0;
  cv::minMaxLoc(agree, &lo, &hi);
  CHECK(lo == 1.0);
  CHECK(hi == 1.0);
  CHECK(confidence_indices(agree).i1 == 1.0);
  CHECK(confidence_indices(agree).i2 == 1.0);
  // No road anywhere: an empty support gives indices of 0, not NaN.
  const cv::Mat none(5, 7, CV_8U, cv::Scalar(0));
  const ConfidenceIndices empty = confidence_indices(merge_maps({none, none}, o, "t"));
  CHECK(empty.support == 0);
  CHECK(empty.i1 == 0.0);
  CHECK(empty.i2 == 0.0);
}

TEST_CASE("ensemble: one member, and identical members, give the member back", "[eval][ensemble]") {
  cv::Mat bytes(16, 16, CV_8U);
  for (int i = 0; i < 256; ++i) bytes.at<uchar>(i / 16, i % 16) = static_cast<uchar>(i);
  for (MergeMethod m : {MergeMethod::Mean, MergeMethod::Weighted, MergeMethod::Max, MergeMethod::LogitMean}) {
    INFO(merge_method_name(m));
    for (std::size_t copies : {1u, 3u}) {
      MergeOptions o = with(m);
      o.weights.assign(copies, 0.9);
      const cv::Mat merged = quantise_probability(merge_maps(std::vector<cv::Mat>(copies, bytes), o, "t"), "t");
      CHECK(cv::countNonZero(merged != bytes) == 0);
    }
  }
  for (std::size_t copies : {1u, 3u}) {
    MergeOptions o = with(MergeMethod::Vote);
    o.thresholds.assign(copies, 100);
    const cv::Mat merged = quantise_probability(merge_maps(std::vector<cv::Mat>(copies, bytes), o, "t"), "t");
    CHECK(cv::countNonZero(merged != (bytes >= 100)) == 0);
  }
}

TEST_CASE("ensemble: bad methods and options are clear errors", "[eval][ensemble]") {
  REQUIRE_THROWS_WITH(parse_merge_method("median", "--method"),
                      Catch::Contains("--method") && Catch::Contains("\"median\"") &&
                          Catch::Contains("mean, weighted, max, logit_mean, vote, confidence"));
  CHECK(parse_merge_method("logit_mean", "--method") == MergeMethod::LogitMean);
  const cv::Mat a(2, 2, CV_8U, cv::Scalar(10));
  MergeOptions w = with(MergeMethod::Weighted);
  w.weights = {1};
  REQUIRE_THROWS_WITH(merge_maps({a, a}, w, "t"), Catch::Contains("1 given for 2 members"));
  w.weights = {1, 0};
  REQUIRE_THROWS_WITH(merge_maps({a, a}, w, "t"), Catch::Contains("weights[1]"));
  MergeOptions c = with(MergeMethod::Confidence);
  c.thresholds = {1, 1};
  c.kernel_size = 4;
  REQUIRE_THROWS_WITH(merge_maps({a, a}, c, "t"), Catch::Contains("kernel_size = 4") && Catch::Contains("odd"));
  c.kernel_size = 5;
  c.alpha = 0.7;  // above ceil(5/2)/5 = 0.6
  REQUIRE_THROWS_WITH(merge_maps({a, a}, c, "t"), Catch::Contains("alpha"));
  const cv::Mat other(3, 2, CV_8U, cv::Scalar(10));
  REQUIRE_THROWS_WITH(merge_maps({a, other}, with(MergeMethod::Mean), "frame um_000001"),
                      Catch::Contains("frame um_000001") && Catch::Contains("member 1"));
  REQUIRE_THROWS_WITH(merge_maps({}, with(MergeMethod::Mean), "t"), Catch::Contains("no member"));
}
