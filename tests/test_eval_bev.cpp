// The devkit's bird's-eye view on the real um_000000 calib, checked against a direct 4x4
// projection of each cell centre.
#include <catch2/catch.hpp>

#include <Eigen/LU>

#include <cmath>

#include "data/calib.h"
#include "eval/bev.h"

using namespace roadfuse;
using namespace roadfuse::eval;

namespace {

const std::string kCalib = std::string(ROADFUSE_TEST_DATA) + "/eval/um_000000.txt";
constexpr int kWidth = 1242, kHeight = 375;

// Image (u, v) of road point (x, 0, z) through P2 * R0_rect * inv(Tr_cam_to_road) in 4x4 form.
Eigen::Vector3d project(const data::Calib& c, double x, double z) {
  Eigen::Matrix4d rect = Eigen::Matrix4d::Identity(), road = Eigen::Matrix4d::Identity();
  rect.topLeftCorner<3, 3>() = c.R0_rect;
  road.topRows<3>() = *c.Tr_cam_to_road;
  Eigen::Vector4d cam = road.inverse() * Eigen::Vector4d(x, 0, z, 1);
  Eigen::Vector3d h = c.P2 * (rect * cam);
  return {h.x() / h.z(), h.y() / h.z(), h.z()};
}

}  // namespace

TEST_CASE("eval: BEV grid of the um_000000 calib", "[eval][bev]") {
  const data::Calib calib = data::read_calib(kCalib);
  REQUIRE(calib.Tr_cam_to_road);
  const BevTransform bev(calib, kWidth, kHeight, kCalib);
  REQUIRE(bev.rows() == 800);  // z: 40 m / 0.05 m
  REQUIRE(bev.cols() == 400);  // x: 20 m / 0.05 m
  REQUIRE(bev.mapped().rows == 800);
  REQUIRE(bev.mapped().cols == 400);

  // Every cell against the direct projection of its centre (1-based pixel convention).
  int64_t expected_mapped = 0, mismatches = 0;
  for (int j = 0; j < 800; ++j) {
    for (int i = 0; i < 400; ++i) {
      const double x = static_cast<float>(-9.975 + 0.05 * i);
      const double z = static_cast<float>(45.975 - 0.05 * j);
      const Eigen::Vector3d uvw = project(calib, x, z);
      const bool inside = uvw.z() > 0 && uvw.x() >= 1 && uvw.y() >= 1 && uvw.x() <= kWidth &&
                          uvw.y() <= kHeight;
      int32_t expected = -1;
      if (inside) {
        ++expected_mapped;
        expected = (int(uvw.y()) - 1) * kWidth + (int(uvw.x()) - 1);
      }
      if (bev.source_index(j, i) != expected) ++mismatches;
    }
  }
  CHECK(mismatches == 0);
  CHECK(bev.mapped_cells() == expected_mapped);
  CHECK(cv::countNonZero(bev.mapped()) == bev.mapped_cells());

  // Geometry of a camera 1.6 m above the road looking forward: the far row (z = 45.975 m, where
  // 20 m span ~315 px) is entirely inside the image; at z = 6.975 m only the middle is (|x| up
  // to about 5.5 m); the nearest row (z = 6.025 m) is mostly below the image's bottom edge
  // (its centre projects to v ~ 378 > 375; the calib's slight roll keeps a few cells inside).
  CHECK(cv::countNonZero(bev.mapped().row(0)) == 400);
  const int near = cv::countNonZero(bev.mapped().row(780));
  CHECK(near > 150);
  CHECK(near < 300);
  CHECK(bev.mapped().at<uint8_t>(780, 0) == 0);
  CHECK(bev.mapped().at<uint8_t>(780, 399) == 0);
  CHECK(bev.mapped().at<uint8_t>(780, 200) == 1);
  CHECK(cv::countNonZero(bev.mapped().row(799)) < near);
  CHECK(bev.mapped().at<uint8_t>(799, 200) == 0);
  // Rows get more coverage further away: each row's mapped count never decreases with z.
  for (int j = 1; j < 800; ++j)
    REQUIRE(cv::countNonZero(bev.mapped().row(j)) <= cv::countNonZero(bev.mapped().row(j - 1)));
  // The farthest cells look at image rows just below the horizon (v ~ 173 + 721*1.6/46).
  const int32_t far_centre = bev.source_index(0, 200);
  CHECK(far_centre / kWidth > 190);
  CHECK(far_centre / kWidth < 215);
  const int32_t near_centre = bev.source_index(780, 200);
  CHECK(near_centre / kWidth > 340);
  CHECK(near_centre / kWidth < 375);
  INFO("mapped cells: " << bev.mapped_cells());
  CHECK(bev.mapped_cells() > 200000);
  CHECK(bev.mapped_cells() < 320000);
}

TEST_CASE("eval: BEV lookup copies the nearest source pixel of any type", "[eval][bev]") {
  const data::Calib calib = data::read_calib(kCalib);
  const BevTransform bev(calib, kWidth, kHeight);
  cv::Mat index(kHeight, kWidth, CV_32S);
  for (int r = 0; r < kHeight; ++r)
    for (int c = 0; c < kWidth; ++c) index.at<int32_t>(r, c) = r * kWidth + c + 1;
  cv::Mat out = bev.to_bev(index);
  REQUIRE(out.type() == CV_32S);
  REQUIRE(out.size() == cv::Size(400, 800));
  int64_t wrong = 0;
  for (int j = 0; j < 800; ++j)
    for (int i = 0; i < 400; ++i)
      if (out.at<int32_t>(j, i) != bev.source_index(j, i) + 1) ++wrong;  // unmapped: 0 = -1 + 1
  CHECK(wrong == 0);

  cv::Mat colour(kHeight, kWidth, CV_8UC3, cv::Scalar(10, 20, 30));
  cv::Mat colour_bev = bev.to_bev(colour);
  CHECK(colour_bev.type() == CV_8UC3);
  CHECK(colour_bev.at<cv::Vec3b>(0, 200) == cv::Vec3b(10, 20, 30));
  CHECK(colour_bev.at<cv::Vec3b>(780, 0) == cv::Vec3b(0, 0, 0));

  CHECK_THROWS_WITH(bev.to_bev(cv::Mat(370, 1224, CV_8U), "um_000042"),
                    Catch::Contains("um_000042") && Catch::Contains("1224x370") &&
                        Catch::Contains("1242x375"));
  data::Calib no_road = calib;
  no_road.Tr_cam_to_road.reset();
  CHECK_THROWS_WITH(BevTransform(no_road, kWidth, kHeight, "calib/000000.txt"),
                    Catch::Contains("calib/000000.txt") && Catch::Contains("Tr_cam_to_road"));
}

TEST_CASE("eval: BEV scoring counts only mapped, valid cells", "[eval][bev]") {
  const data::Calib calib = data::read_calib(kCalib);
  const BevTransform bev(calib, kWidth, kHeight);
  // Road in the bottom 120 image rows, invalid in the top 100.
  cv::Mat road = cv::Mat::zeros(kHeight, kWidth, CV_8U), valid = cv::Mat::ones(kHeight, kWidth, CV_8U);
  road.rowRange(kHeight - 120, kHeight).setTo(1);
  valid.rowRange(0, 100).setTo(0);
  cv::Mat prob = road * 255;

  RoadEvaluator ev;
  add_in_bev(ev, bev, prob, road, valid, "um", "um_000000");
  const RoadMetrics m = ev.metrics("um");
  int64_t mapped_valid = 0, mapped_road = 0;
  for (int j = 0; j < 800; ++j)
    for (int i = 0; i < 400; ++i) {
      int32_t s = bev.source_index(j, i);
      if (s < 0 || !valid.at<uint8_t>(s / kWidth, s % kWidth)) continue;
      ++mapped_valid;
      mapped_road += road.at<uint8_t>(s / kWidth, s % kWidth);
    }
  CHECK(m.positives + m.negatives == mapped_valid);
  CHECK(m.positives == mapped_road);
  CHECK(m.positives > 0);
  CHECK(m.negatives > 0);
  CHECK(m.maxf == Approx(0.99999999995).margin(1e-12));

  // A float probability map goes through the same quantisation as bytes.
  cv::Mat prob_float;
  road.convertTo(prob_float, CV_32F);
  RoadEvaluator ev_float;
  add_in_bev(ev_float, bev, prob_float, road, valid, "um");
  CHECK(ev_float.histogram("um").road == ev.histogram("um").road);
}
