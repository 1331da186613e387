// The bird's-eye-view inputs (data/bev.h): the LiDAR grid against its numpy reference on the real
// um_000000 scan (scripts/make_bev_fixture.py wrote tests/data/bev/um_000000_bev.json), the
// geometry shared with the devkit's warp, the way back to perspective, and the data.view rules.
#include <catch2/catch.hpp>

#include <Eigen/LU>
#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <string>

#include "data/bev.h"
#include "data/calib.h"
#include "data/modality.h"
#include "data/options.h"
#include "data/pointcloud.h"

using namespace roadfuse::data;

namespace {

const std::string kKitti = ROADFUSE_TEST_DATA "/kitti/training";
const std::string kCalib = kKitti + "/calib/um_000000.txt";

const cv::Mat& channel(const LidarBev& bev, const std::string& name) {
  if (name == "height_max") return bev.height_max;
  if (name == "height_min") return bev.height_min;
  if (name == "intensity") return bev.intensity;
  if (name == "density") return bev.density;
  if (name == "height_var") return bev.height_var;
  return bev.empty;
}

const char* const kChannels[] = {"height_max", "height_min", "intensity", "density", "height_var", "empty"};

}  // namespace

TEST_CASE("data: the BEV LiDAR grid of um_000000 matches its numpy reference", "[data][bev]") {
  std::ifstream in(ROADFUSE_TEST_DATA "/bev/um_000000_bev.json");
  REQUIRE(in);
  const nlohmann::json fixture = nlohmann::json::parse(in);
  const PointCloud cloud = read_point_cloud(kKitti + "/velodyne/um_000000.bin");
  REQUIRE(cloud.size() == fixture.at("points").get<size_t>());
  const Calib calib = read_calib(kCalib);
  REQUIRE(fixture.at("grids").size() == 2);
  for (const auto& g : fixture.at("grids")) {
    const double cell = g.at("cell_m").get<double>();
    INFO("cell " << cell << " m");
    const LidarBev bev = make_lidar_bev(cloud, calib, bev_grid(cell), kCalib);
    REQUIRE(bev.empty.rows == g.at("rows").get<int>());
    REQUIRE(bev.empty.cols == g.at("cols").get<int>());
    CHECK(bev.empty.rows * bev.empty.cols - cv::countNonZero(bev.empty) == g.at("filled_cells").get<int>());
    for (const char* name : kChannels) {
      INFO(name);
      const cv::Mat& m = channel(bev, name);
      REQUIRE(m.type() == CV_32F);
      double sum = 0;
      for (int r = 0; r < m.rows; ++r)
        for (int c = 0; c < m.cols; ++c) sum += m.at<float>(r, c);
      double lo, hi;
      cv::minMaxLoc(m, &lo, &hi);
      const auto& s = g.at("stats").at(name);
      CHECK(sum == Approx(s.at("sum").get<double>()).epsilon(1e-9).margin(1e-9));
      CHECK(lo == Approx(s.at("min").get<double>()).margin(1e-7));
      CHECK(hi == Approx(s.at("max").get<double>()).margin(1e-7));
    }
    for (const auto& sample : g.at("samples")) {
      const int r = sample.at("row").get<int>(), c = sample.at("col").get<int>();
      INFO("cell row " << r << " col " << c);
      for (const char* name : kChannels) CHECK(channel(bev, name).at<float>(r, c) == Approx(sample.at(name).get<double>()).margin(1e-6));
    }
  }
  // The real scan has cells of every kind: ground (about 0 m), a few cars and walls above it.
  const LidarBev devkit = make_lidar_bev(cloud, calib, bev_grid(0.05), kCalib);
  double lo, hi;
  cv::minMaxLoc(devkit.height_max, &lo, &hi);
  CHECK(hi > 1.0);
  CHECK(lo < 0.0);
}

TEST_CASE("data: a road-plane point lands in the BEV cell whose centre maps to its pixel", "[data][bev]") {
  const Calib calib = read_calib(kCalib);
  const int width = 1242, height = 375;
  const BevTransform bev(calib, width, height, kCalib);
  const Eigen::Matrix4d road_to_velo = velo_to_road(calib).inverse();
  const Eigen::Matrix<double, 3, 4> velo_to_image = calib.velo_to_image();
  int checked = 0;
  for (const auto& [row, col] : {std::pair{100, 200}, {400, 250}, {700, 180}, {790, 399}, {300, 10}}) {
    // The cell centre on the road plane (Y = 0), as a velodyne point.
    const double x = -10.0 + 0.05 * (col + 0.5), z = 46.0 - 0.05 * (row + 0.5);
    const Eigen::Vector4d velo = road_to_velo * Eigen::Vector4d(x, 0.0, z, 1.0);
    PointCloud cloud;
    cloud.xyzi = {float(velo.x()), float(velo.y()), float(velo.z()), 0.5f};
    const LidarBev grid = make_lidar_bev(cloud, calib, bev_grid(0.05), kCalib);
    INFO("cell row " << row << " col " << col);
    REQUIRE(grid.empty.at<float>(row, col) == 0.0f);
    CHECK(std::abs(grid.height_max.at<float>(row, col)) < 1e-5);
    CHECK(grid.intensity.at<float>(row, col) == 0.5f);
    CHECK(grid.density.at<float>(row, col) == Approx(std::log(2.0)));
    if (bev.source_index(row, col) < 0) continue;  // outside the camera's view
    const Eigen::Vector3d h = velo_to_image * velo;
    const int u = int(std::floor(h.x() / h.z())), v = int(std::floor(h.y() / h.z()));
    // The devkit's pixel of the cell is (floor(u) - 1, floor(v) - 1) of its 1-based centre, the
    // same point; float32 cell centres may move it by one pixel.
    const int s = bev.source_index(row, col);
    CHECK(std::abs(s % width - (u - 1)) <= 1);
    CHECK(std::abs(s / width - (v - 1)) <= 1);
    ++checked;
  }
  CHECK(checked >= 3);
}

TEST_CASE("data: BEV cells pool their points: mean intensity, variance, density, empty mask", "[data][bev]") {
  const Calib calib = read_calib(kCalib);
  const Eigen::Matrix4d road_to_velo = velo_to_road(calib).inverse();
  PointCloud cloud;
  const double heights[] = {0.0, 0.1, 0.3}, intensities[] = {0.2, 0.4, 0.9};
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector4d p = road_to_velo * Eigen::Vector4d(0.3 + 0.01 * k, -heights[k], 20.1, 1.0);
    cloud.xyzi.insert(cloud.xyzi.end(), {float(p.x()), float(p.y()), float(p.z()), float(intensities[k])});
  }
  // A point outside the grid (60 m ahead) counts nowhere.
  const Eigen::Vector4d far = road_to_velo * Eigen::Vector4d(0.0, 0.0, 60.0, 1.0);
  cloud.xyzi.insert(cloud.xyzi.end(), {float(far.x()), float(far.y()), float(far.z()), 1.0f});
  const LidarBev bev = make_lidar_bev(cloud, calib, bev_grid(0.25), kCalib);
  const int row = int(std::floor((46.0 - 20.1) / 0.25)), col = int(std::floor((0.3 + 10.0) / 0.25));
  CHECK(cv::countNonZero(1.0f - bev.empty) == 1);
  CHECK(bev.empty.at<float>(row, col) == 0.0f);
  CHECK(bev.height_max.at<float>(row, col) == Approx(0.3).margin(1e-5));
  CHECK(bev.height_min.at<float>(row, col) == Approx(0.0).margin(1e-5));
  CHECK(bev.intensity.at<float>(row, col) == Approx(0.5).margin(1e-6));
  CHECK(bev.density.at<float>(row, col) == Approx(std::log(4.0)));
  const double mean = 0.4 / 3;
  const double var = ((0 - mean) * (0 - mean) + (0.1 - mean) * (0.1 - mean) + (0.3 - mean) * (0.3 - mean)) / 3;
  CHECK(bev.height_var.at<float>(row, col) == Approx(var).margin(1e-6));
  CHECK(bev.empty.at<float>(0, 0) == 1.0f);
  CHECK(bev.height_max.at<float>(0, 0) == 0.0f);
  // The stacked modality: six channels in that order, each normalised on its own scale.
  const cv::Mat stacked = bev.stacked();
  REQUIRE(stacked.type() == CV_32FC(6));
  const cv::Mat norm = modality("lidar_bev").normalize(stacked, {});
  REQUIRE(norm.type() == CV_32FC(6));
  const cv::Vec<float, 6> v = norm.at<cv::Vec<float, 6>>(row, col);
  CHECK(v[0] == Approx((0.3 + 3) / 6).margin(1e-5));
  CHECK(v[2] == Approx(0.5).margin(1e-6));
  CHECK(v[3] == Approx(std::log(4.0) / std::log(65.0)).margin(1e-6));
  CHECK(v[4] == Approx(std::log1p(var / 1e-4) / std::log1p(1e4)).margin(1e-5));
  CHECK(v[5] == 0.0f);
  CHECK(norm.at<cv::Vec<float, 6>>(0, 0)[5] == 1.0f);
}

TEST_CASE("data: the way back from BEV to perspective", "[data][bev]") {
  const Calib calib = read_calib(kCalib);
  const int width = 1242, height = 375;
  const BevTransform bev(calib, width, height, kCalib);
  cv::Mat index(bev.rows(), bev.cols(), CV_32S);
  for (int r = 0; r < bev.rows(); ++r)
    for (int c = 0; c < bev.cols(); ++c) index.at<int32_t>(r, c) = r * bev.cols() + c + 1;
  const cv::Mat back = bev.to_perspective(index);
  REQUIRE(back.size() == cv::Size(width, height));
  CHECK(back.at<int32_t>(100, 621) == 0);  // above the horizon
  CHECK(back.at<int32_t>(180, 621) == 0);  // the road beyond 46 m
  CHECK(back.at<int32_t>(250, 10) == 0);   // the left border at 15 m: more than 10 m to the side
  int hits = 0;
  for (const auto& [row, col] : {std::pair{250, 621}, {300, 400}, {360, 900}, {220, 700}}) {
    const int32_t k = back.at<int32_t>(row, col);
    INFO("pixel row " << row << " col " << col);
    REQUIRE(k > 0);
    // The cell's centre maps to about this pixel (within the cell's footprint in the image).
    const int r = (k - 1) / bev.cols(), c = (k - 1) % bev.cols();
    const Eigen::Vector3d h = bev.homography() * Eigen::Vector3d(-9.975 + 0.05 * c, 45.975 - 0.05 * r, 1.0);
    CHECK(std::abs(h.x() / h.z() - (col + 1.5)) < 4.0);
    CHECK(std::abs(h.y() / h.z() - (row + 1.5)) < 4.0);
    ++hits;
  }
  CHECK(hits == 4);
  CHECK_THROWS_WITH(bev.to_perspective(cv::Mat::zeros(10, 10, CV_8U), "x"),
                    Catch::StartsWith("x: is 10x10 but the BEV grid is 400x800"));
}

TEST_CASE("data: data.view and data.bev.cell_m rules name the key", "[data][bev]") {
  CHECK_THROWS_WITH(check_bev_cell(0.3), Catch::StartsWith("data.bev.cell_m: 0.3") && Catch::Contains("do not tile"));
  CHECK_THROWS_WITH(check_bev_cell(0.0), Catch::StartsWith("data.bev.cell_m: must be in (0, 2]"));
  CHECK_NOTHROW(check_bev_cell(0.05));
  CHECK(bev_grid(0.25).rows() == 160);
  CHECK(bev_grid(0.25).cols() == 80);
  DataOptions o;
  o.inputs = {"lidar_bev"};
  CHECK_THROWS_WITH(check_data_options(o), Catch::StartsWith("data.inputs: \"lidar_bev\" is a map of the bird's-eye-view grid"));
  o.view = "bev";
  o.bev_cell_m = 0.25;
  CHECK_THROWS_WITH(check_data_options(o),
                    Catch::StartsWith("data.height/data.width: 125x414 but data.view \"bev\"") &&
                        Catch::Contains("set data.height 160 and data.width 80"));
  o.height = 160;
  o.width = 80;
  CHECK_NOTHROW(check_data_options(o));
  o.view = "top";
  CHECK_THROWS_WITH(check_data_options(o), "data.view: expected \"perspective\" or \"bev\", got \"top\"");
  CHECK(is_bev_modality("lidar_bev"));
  CHECK_FALSE(is_bev_modality("adi"));
}
