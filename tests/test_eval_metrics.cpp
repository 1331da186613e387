// KITTI-devkit metrics on hand-built cases whose numbers are worked out here from the formulas.
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>

#include "eval/metrics.h"

using namespace roadfuse::eval;

namespace {

cv::Mat bytes(int rows, int cols, uint8_t value) { return cv::Mat(rows, cols, CV_8U, cv::Scalar(value)); }

// The devkit's F for given precision and recall.
double devkit_f(double p, double r) { return 2.0 * (p * r) / (p + r + 1e-10); }
double devkit_precision(double tp, double fp) { return tp / (tp + fp + 1e-10); }

}  // namespace

TEST_CASE("eval: byte >= k is the devkit's float32 b/255 >= k/255.0 test", "[eval][metrics]") {
  for (int b = 0; b < 256; ++b) {
    double value = static_cast<float>(b) / 255.0f;  // cur_prob.astype('f4') / 255
    for (int k = 0; k < 256; ++k) {
      double threshold = k / 255.0;
      INFO("b=" << b << " k=" << k);
      REQUIRE((value >= threshold) == (b >= k));
    }
  }
}

TEST_CASE("eval: quantisation of float probabilities rounds to the nearest byte", "[eval][metrics]") {
  CHECK(probability_to_byte(0.0f) == 0);
  CHECK(probability_to_byte(1.0f) == 255);
  CHECK(probability_to_byte(-0.5f) == 0);
  CHECK(probability_to_byte(2.0f) == 255);
  CHECK(probability_to_byte(0.5f) == 128);  // 127.5 rounds up
  CHECK(probability_to_byte(100.0f / 255.0f) == 100);
  CHECK(probability_to_byte(100.4f / 255.0f) == 100);
  CHECK(probability_to_byte(100.6f / 255.0f) == 101);
  CHECK_THROWS_WITH(probability_to_byte(std::numeric_limits<float>::quiet_NaN()),
                    Catch::Contains("NaN"));
  cv::Mat f(1, 2, CV_32F);
  f.at<float>(0, 0) = 0.25f;
  f.at<float>(0, 1) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_WITH(quantise_probability(f, "frame um_000001"),
                    Catch::Contains("um_000001") && Catch::Contains("column 1"));
}

TEST_CASE("eval: a perfect prediction gives MaxF 0.99999999995", "[eval][metrics]") {
  // A KITTI-sized frame: bottom 160 rows road (prob 255), the rest non-road (prob 0), all
  // valid. With P = TP/(TP+1e-10) and R = 1, F = 2PR/(P+R+1e-10) is 0.99999999995 up to a
  // 1e-10/TP term (about 5e-16 here; with only 100 road pixels it would be 5e-13).
  const int rows = 375, cols = 1242, road_rows = 160;
  const double n_road = double(road_rows) * cols;
  cv::Mat road = bytes(rows, cols, 0), prob = bytes(rows, cols, 0);
  road.rowRange(rows - road_rows, rows).setTo(1);
  prob.rowRange(rows - road_rows, rows).setTo(255);
  RoadEvaluator ev;
  ev.add(prob, road, bytes(rows, cols, 1), "um");
  RoadMetrics m = ev.metrics("um");
  double p = devkit_precision(n_road, 0);
  CHECK(m.maxf == devkit_f(p, 1.0));
  CHECK(m.maxf == Approx(0.99999999995).epsilon(0).margin(1e-14));
  CHECK(m.maxf < 1.0);
  // Every k in 1..255 separates perfectly; the first one wins.
  CHECK(m.threshold_byte == 1);
  CHECK(m.threshold == 1.0 / 255.0);
  CHECK(m.tp == int64_t(n_road));
  CHECK(m.fp == 0);
  CHECK(m.fn == 0);
  CHECK(m.tn == int64_t(rows) * cols - int64_t(n_road));
  CHECK(m.precision == 1.0);
  CHECK(m.recall == 1.0);
  CHECK(m.fpr == 0.0);
  CHECK(m.fnr == 0.0);
  CHECK(m.iou == 1.0);
  CHECK(m.ap == Approx(p).epsilon(0).margin(1e-15));
  CHECK(m.frames == 1);
  // The overall pool equals the only category.
  CHECK(ev.metrics("all").maxf == m.maxf);
}

TEST_CASE("eval: a constant prediction predicts everything road up to its byte", "[eval][metrics]") {
  // 30 road and 70 non-road valid pixels, every prediction 200.
  cv::Mat road = bytes(10, 10, 0);
  road.rowRange(0, 3).setTo(1);
  RoadEvaluator ev;
  ev.add(bytes(10, 10, 200), road, bytes(10, 10, 1), "uu");
  RoadMetrics m = ev.metrics("uu");
  double p = devkit_precision(30, 70);
  CHECK(m.maxf == devkit_f(p, 1.0));
  CHECK(m.threshold_byte == 0);  // k = 0..200 tie; first k
  CHECK(m.tp == 30);
  CHECK(m.fp == 70);
  CHECK(m.fn == 0);
  CHECK(m.tn == 0);
  CHECK(m.precision == Approx(0.3).margin(1e-7));
  CHECK(m.recall == 1.0);
  CHECK(m.fpr == 1.0);
  CHECK(m.iou == Approx(0.3).margin(1e-7));
  // Every recall level is reached at k <= 200 with precision p; k > 200 adds only precision 0.
  CHECK(m.ap == Approx(p).epsilon(0).margin(1e-15));
  PrCurve c = ev.curve("uu");
  CHECK(c.recall[200] == 1.0);
  CHECK(c.recall[201] == 0.0);
  CHECK(c.precision[201] == 0.0);
}

TEST_CASE("eval: an all-invalid image counts nowhere and gives defined zeros", "[eval][metrics]") {
  RoadEvaluator ev;
  ev.add(bytes(5, 5, 255), bytes(5, 5, 1), bytes(5, 5, 0), "umm");
  RoadMetrics m = ev.metrics("umm");
  CHECK(m.positives == 0);
  CHECK(m.negatives == 0);
  CHECK(m.tp + m.fp + m.fn + m.tn == 0);
  for (double v : {m.maxf, m.ap, m.precision, m.recall, m.fpr, m.fnr, m.iou, m.threshold}) {
    CHECK_FALSE(std::isnan(v));
    CHECK(v == 0.0);
  }
  CHECK(m.frames == 1);

  // Invalid pixels do not change another image's numbers, not even as true negatives.
  RoadEvaluator a, b;
  cv::Mat road = bytes(4, 4, 0);
  road.row(0).setTo(1);
  cv::Mat prob = bytes(4, 4, 10);
  prob.row(0).setTo(240);
  a.add(prob, road, bytes(4, 4, 1), "um");
  b.add(prob, road, bytes(4, 4, 1), "um");
  b.add(bytes(4, 4, 255), bytes(4, 4, 0), bytes(4, 4, 0), "um");
  CHECK(a.metrics("um").tn == b.metrics("um").tn);
  CHECK(a.metrics("um").maxf == b.metrics("um").maxf);
}

TEST_CASE("eval: pooling is a micro-average and differs from averaging images", "[eval][metrics]") {
  // Image A: 10 road pixels at 255, 10 non-road at 0 -> perfect on its own.
  // Image B: 2 road pixels at 100, 18 non-road pixels: 8 at 150, 10 at 0.
  cv::Mat road_a = bytes(1, 20, 0), prob_a = bytes(1, 20, 0);
  road_a.colRange(0, 10).setTo(1);
  prob_a.colRange(0, 10).setTo(255);
  cv::Mat road_b = bytes(1, 20, 0), prob_b = bytes(1, 20, 0);
  road_b.colRange(0, 2).setTo(1);
  prob_b.colRange(0, 2).setTo(100);
  prob_b.colRange(2, 10).setTo(150);
  cv::Mat valid = bytes(1, 20, 1);

  RoadEvaluator ev;
  ev.add(prob_a, road_a, valid, "um", "A");
  ev.add(prob_b, road_b, valid, "um", "B");
  RoadMetrics m = ev.metrics("um");
  CHECK(m.positives == 12);
  CHECK(m.negatives == 28);
  // Pooled candidates, by hand:
  //   k in 1..100:   TP 12, FP 8  -> P = 12/20,   R = 1
  //   k in 101..150: TP 10, FP 8  -> P = 10/18,   R = 10/12
  //   k in 151..255: TP 10, FP 0  -> P = 10/10,   R = 10/12
  //   k = 0:         TP 12, FP 28
  double f_low = devkit_f(devkit_precision(12, 8), 1.0);
  double f_high = devkit_f(devkit_precision(10, 0), 10.0 / 12.0);
  REQUIRE(f_high > f_low);
  CHECK(m.maxf == f_high);
  CHECK(m.threshold_byte == 151);
  CHECK(m.tp == 10);
  CHECK(m.fp == 0);
  CHECK(m.fn == 2);
  CHECK(m.tn == 28);
  CHECK(m.recall == Approx(10.0 / 12.0).margin(1e-7));
  CHECK(m.iou == Approx(10.0 / 12.0).margin(1e-7));
  CHECK(m.fnr == Approx(2.0 / 12.0).margin(1e-7));

  // The mean of per-image MaxF is something else.
  RoadEvaluator only_a, only_b;
  only_a.add(prob_a, road_a, valid, "um");
  only_b.add(prob_b, road_b, valid, "um");
  double mean_of_images = (only_a.metrics("um").maxf + only_b.metrics("um").maxf) / 2;
  CHECK(std::abs(mean_of_images - m.maxf) > 0.05);

  // AP by hand: recall levels <= 10/12 reach precision 1 (k >= 151); levels 0.9, 1.0 only
  // reach recall 1 at k <= 100, best precision 12/20.
  double expected_ap = (9 * devkit_precision(10, 0) + 2 * devkit_precision(12, 8)) / 11.0;
  CHECK(m.ap == Approx(expected_ap).epsilon(0).margin(1e-15));
}

TEST_CASE("eval: categories pool separately and 'all' pools everything", "[eval][metrics]") {
  cv::Mat valid = bytes(1, 4, 1);
  cv::Mat road = bytes(1, 4, 0);
  road.colRange(0, 2).setTo(1);
  cv::Mat prob = bytes(1, 4, 0);
  prob.colRange(0, 2).setTo(200);
  cv::Mat bad = bytes(1, 4, 0);
  bad.colRange(2, 4).setTo(200);  // predicts the non-road half
  RoadEvaluator ev;
  ev.add(prob, road, valid, "uu");
  ev.add(bad, road, valid, "um");
  ev.add(prob, road, valid, "umm");
  CHECK(ev.categories() == std::vector<std::string>{"um", "umm", "uu", "all"});
  CHECK(ev.metrics("all").positives == 6);
  CHECK(ev.metrics("all").negatives == 6);
  CHECK(ev.metrics("all").frames == 3);
  CHECK(ev.metrics("uu").frames == 1);
  CHECK(ev.metrics("uu").maxf > 0.99);
  CHECK(ev.metrics("um").maxf < ev.metrics("all").maxf);
  CHECK_THROWS_WITH(ev.metrics("xx"), Catch::Contains("'xx'"));
  CHECK_THROWS_WITH(ev.add(prob, road, valid, "all"), Catch::Contains("reserved"));

  // merge() of split evaluators equals one evaluator over everything.
  RoadEvaluator first, second;
  first.add(prob, road, valid, "uu");
  first.add(bad, road, valid, "um");
  second.add(prob, road, valid, "umm");
  first.merge(second);
  CHECK(first.metrics("all").maxf == ev.metrics("all").maxf);
  CHECK(first.metrics("all").frames == 3);
  CHECK(first.histogram("um").non_road == ev.histogram("um").non_road);
}

TEST_CASE("eval: first k wins when F ties", "[eval][metrics]") {
  // One non-road pixel at 40 and one road pixel at 90: every k in 41..90 separates them, so F
  // ties over the plateau; the devkit's argmax takes k = 41 (a last-k rule would give 90).
  cv::Mat road = bytes(1, 2, 0);
  road.at<uint8_t>(0, 1) = 1;
  cv::Mat prob = bytes(1, 2, 40);
  prob.at<uint8_t>(0, 1) = 90;
  RoadEvaluator ev;
  ev.add(prob, road, bytes(1, 2, 1), "um");
  CHECK(ev.metrics("um").threshold_byte == 41);
  CHECK(ev.metrics("um").threshold == 41.0 / 255.0);
}

TEST_CASE("eval: AP over 11 recall levels on a hand-made curve", "[eval][metrics]") {
  // Histogram directly: road pixels: 5 at byte 250, 3 at 200, 2 at 100;
  // non-road: 1 at 220, 4 at 150, 10 at 50.
  RoadHistogram h;
  h.road[250] = 5;
  h.road[200] = 3;
  h.road[100] = 2;
  h.non_road[220] = 1;
  h.non_road[150] = 4;
  h.non_road[50] = 10;
  PrCurve c;
  RoadMetrics m = metrics_from_histogram(h, &c);
  // Operating points (TP, FP) by threshold range:
  //  k 221..250: (5,0)  R .5   k 201..220: (5,1) R .5   k 151..200: (8,1) R .8
  //  k 101..150: (8,5)  R .8   k 51..100:  (10,5) R 1   k 0..50:    (10,15) R 1
  const double p50 = devkit_precision(5, 0), p80 = devkit_precision(8, 1),
               p100 = devkit_precision(10, 5);
  // Levels 0..0.5 (6 levels) reach precision p50; 0.6, 0.7, 0.8 (3 levels) reach p80 (as in
  // numpy, level 8 is 8 * 0.1, which equals the double 0.8 that recall 8/10 gives); 0.9 and 1.0
  // (2 levels) reach p100.
  REQUIRE(8 * 0.1 == 8.0 / 10.0);
  const double expected = (6 * p50 + 3 * p80 + 2 * p100) / 11.0;
  CHECK(m.ap == Approx(expected).epsilon(0).margin(1e-15));
  CHECK(c.recall[200] == Approx(0.8));
  CHECK(m.maxf == std::max({devkit_f(p50, 0.5), devkit_f(p80, 0.8), devkit_f(p100, 1.0)}));
  CHECK(m.threshold_byte == 151);  // F(8,1) is the largest
  CHECK(m.iou == Approx(8.0 / 11.0).margin(1e-7));
  CHECK(m.precision == Approx(8.0 / 9.0).margin(1e-7));
}

TEST_CASE("eval: masks and sizes are checked", "[eval][metrics]") {
  RoadEvaluator ev;
  CHECK_THROWS_WITH(ev.add(bytes(2, 3, 0), bytes(2, 2, 0), bytes(2, 3, 1), "um", "um_000007"),
                    Catch::Contains("um_000007") && Catch::Contains("road mask is 2x2") &&
                        Catch::Contains("3x2"));
  CHECK_THROWS_WITH(ev.add(bytes(2, 3, 0), bytes(2, 3, 0), cv::Mat(2, 3, CV_32F), "um", "x"),
                    Catch::Contains("valid mask"));
  CHECK(ev.empty());
  // Float probabilities score like their bytes.
  cv::Mat f(1, 3, CV_32F);
  f.at<float>(0, 0) = 0.9f;
  f.at<float>(0, 1) = 0.2f;
  f.at<float>(0, 2) = 0.6f;
  cv::Mat b = quantise_probability(f, "f");
  cv::Mat road = bytes(1, 3, 0);
  road.at<uint8_t>(0, 0) = 1;
  RoadEvaluator from_float, from_bytes;
  from_float.add(f, road, bytes(1, 3, 1), "um");
  from_bytes.add(b, road, bytes(1, 3, 1), "um");
  CHECK(from_float.histogram("um").road == from_bytes.histogram("um").road);
  CHECK(b.at<uint8_t>(0, 0) == 230);
}
