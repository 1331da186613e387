// Overlays (TP green, FP blue, FN red) and PR-curve pictures.
#include <catch2/catch.hpp>

#include <opencv2/imgcodecs.hpp>

#include <filesystem>

#include "eval/pictures.h"
#include "tests/test_helpers.h"

using namespace roadfuse::eval;
namespace fs = std::filesystem;

TEST_CASE("eval: overlay colours TP green, FP blue, FN red at the threshold", "[eval][pictures]") {
  // Pixels: 0 TP, 1 FP, 2 FN, 3 TN, 4 invalid (would be TP).
  cv::Mat image(1, 5, CV_8UC3, cv::Scalar(100, 100, 100));
  cv::Mat road = (cv::Mat_<uint8_t>(1, 5) << 1, 0, 1, 0, 1);
  cv::Mat valid = (cv::Mat_<uint8_t>(1, 5) << 1, 1, 1, 1, 0);
  cv::Mat prob = (cv::Mat_<uint8_t>(1, 5) << 200, 150, 99, 20, 255);
  cv::Mat full = overlay_outcome(image, prob, road, valid, 100, 1.0);
  CHECK(full.at<cv::Vec3b>(0, 0) == cv::Vec3b(0, 255, 0));
  CHECK(full.at<cv::Vec3b>(0, 1) == cv::Vec3b(255, 0, 0));
  CHECK(full.at<cv::Vec3b>(0, 2) == cv::Vec3b(0, 0, 255));  // 99 < 100: missed road
  CHECK(full.at<cv::Vec3b>(0, 3) == cv::Vec3b(100, 100, 100));
  CHECK(full.at<cv::Vec3b>(0, 4) == cv::Vec3b(100, 100, 100));
  // The threshold decides: at 99 the third pixel becomes a true positive.
  CHECK(overlay_outcome(image, prob, road, valid, 99, 1.0).at<cv::Vec3b>(0, 2) == cv::Vec3b(0, 255, 0));
  // Half blending keeps the image visible.
  cv::Mat half = overlay_outcome(image, prob, road, valid, 100, 0.5);
  CHECK(half.at<cv::Vec3b>(0, 0)[0] == 50);
  CHECK(std::abs(int(half.at<cv::Vec3b>(0, 0)[1]) - 178) <= 1);
  CHECK(image.at<cv::Vec3b>(0, 0) == cv::Vec3b(100, 100, 100));  // input untouched
  CHECK_THROWS_WITH(overlay_outcome(image, prob.colRange(0, 4), road, valid, 100),
                    Catch::Contains("size"));
}

TEST_CASE("eval: PR curve picture and atomic PNG writing", "[eval][pictures]") {
  // Two categories with different curves.
  RoadEvaluator ev;
  cv::Mat road = cv::Mat::zeros(20, 20, CV_8U);
  road.rowRange(10, 20).setTo(1);
  cv::Mat prob(20, 20, CV_8U);
  for (int r = 0; r < 20; ++r) prob.row(r).setTo(r * 12);
  ev.add(prob, road, cv::Mat::ones(20, 20, CV_8U), "um");
  ev.add(255 - prob, road, cv::Mat::ones(20, 20, CV_8U), "uu");
  const auto series = pr_series_by_category(ev);
  REQUIRE(series.size() == 3);
  CHECK(series[0].label == "um");
  CHECK(series[2].label == "all");
  const cv::Mat img = pr_curve_image(series, "test model", 640, 480);
  REQUIRE(img.type() == CV_8UC3);
  REQUIRE(img.size() == cv::Size(640, 480));
  // Curves are drawn in colour: count strongly coloured pixels.
  int coloured = 0;
  for (int r = 0; r < img.rows; ++r)
    for (int c = 0; c < img.cols; ++c) {
      const cv::Vec3b p = img.at<cv::Vec3b>(r, c);
      if (std::max({p[0], p[1], p[2]}) - std::min({p[0], p[1], p[2]}) > 80) ++coloured;
    }
  CHECK(coloured > 500);
  // um is perfect, so its curve reaches the top-right corner (recall 1, precision ~1) region.
  CHECK(ev.metrics("um").maxf > 0.999);
  CHECK_THROWS(pr_curve_image(series, "", 50, 50));

  const fs::path dir = roadfuse::test::fresh_dir("eval_pictures");
  const std::string path = (dir / "pr_curve.png").string();
  write_png_atomic(path, img);
  const cv::Mat back = cv::imread(path, cv::IMREAD_COLOR);
  REQUIRE(back.size() == img.size());
  CHECK(cv::norm(back, img, cv::NORM_INF) == 0);
  CHECK_THROWS_WITH(write_png_atomic((dir / "missing" / "x.png").string(), img),
                    Catch::Contains("missing"));
  fs::remove_all(dir);
}

TEST_CASE("eval: the gate picture stacks one heat-map panel per stream", "[eval][pictures][attention]") {
  const cv::Mat image(40, 60, CV_8UC3, cv::Scalar(128, 128, 128));
  // rgb trusted on the left half, adi on the right (weights at a quarter of the size).
  cv::Mat rgb(10, 15, CV_32F, cv::Scalar(0.0f));
  rgb(cv::Rect(0, 0, 7, 10)).setTo(1.0f);
  const cv::Mat adi = 1.0f - rgb;
  const cv::Mat picture = gate_picture(image, {rgb, adi}, {"rgb", "adi"});
  REQUIRE(picture.type() == CV_8UC3);
  REQUIRE(picture.size() == cv::Size(60, 80));
  // jet: weight 1 is red (high R, low B), weight 0 blue; the label sits in the top rows.
  auto bgr = [&](int y, int x) { return picture.at<cv::Vec3b>(y, x); };
  CHECK(bgr(35, 5)[2] > bgr(35, 5)[0] + 40);    // rgb panel, left: red
  CHECK(bgr(35, 55)[0] > bgr(35, 55)[2] + 40);  // rgb panel, right: blue
  CHECK(bgr(75, 55)[2] > bgr(75, 55)[0] + 40);  // adi panel, right: red
  CHECK(bgr(75, 5)[0] > bgr(75, 5)[2] + 40);    // adi panel, left: blue
  CHECK_THROWS_WITH(gate_picture(image, {rgb}, {"rgb", "adi"}), Catch::Contains("one name per weight map"));
  CHECK_THROWS_WITH(gate_picture(image, {cv::Mat(10, 15, CV_8U)}, {"rgb"}), Catch::Contains("CV_32F"));
}
