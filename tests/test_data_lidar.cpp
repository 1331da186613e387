// LiDAR -> camera projection, Delaunay densification, ALT/ADI/depth/intensity images and .npy,
// on the real um_000000 scan and on synthetic inputs with known answers.
#include <catch2/catch.hpp>
#include <Eigen/LU>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <set>

#include "data/calib.h"
#include "data/delaunay.h"
#include "data/kitti.h"
#include "data/lidar_images.h"
#include "data/npy.h"
#include "data/pointcloud.h"
#include "data/projection.h"
#include "nn/atomic_file.h"
#include "nn/rng.h"
#include "tests/test_helpers.h"

using namespace roadfuse::data;
using namespace roadfuse::test;
namespace fs = std::filesystem;

namespace {

constexpr int kWidth = 1242, kHeight = 375;

double median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

// Uniform in [lo, hi) from the project's RNG.
std::vector<double> uniform(roadfuse::nn::Rng& rng, size_t n, double lo, double hi) {
  std::vector<double> v(n);
  for (auto& x : v) x = lo + (hi - lo) * rng.uniform();
  return v;
}

// A calib whose camera looks along velodyne +x: identity rectification, a simple pinhole P2.
Calib simple_calib() {
  Calib c;
  c.P0 = c.P1 = c.P3 = Matrix34d::Zero();
  c.P2 << 100, 0, 50, 0, 0, 100, 40, 0, 0, 0, 1, 0;
  c.R0_rect.setIdentity();
  c.Tr_velo_to_cam << 0, -1, 0, 0, 0, 0, -1, 0, 1, 0, 0, 0;  // cam x = -y, y = -z, z = x
  c.Tr_imu_to_velo = Matrix34d::Zero();
  return c;
}

}  // namespace

TEST_CASE("data: 18932 points of um_000000 land in the image; z-buffering keeps the nearest", "[data][projection]") {
  const Calib calib = read_calib(kRoadCalib);
  const PointCloud cloud = read_velodyne_bin(kRoadBin);
  const ProjectedPoints points = project_points(cloud, calib, kWidth, kHeight);
  // SOURCE.md's count: 0 <= u < W and 0 <= v < H, before z-buffering (camera z > 0 and > 0.1 m
  // give the same count here; rounding u, v to the nearest pixel instead would give 18912).
  CHECK(points.in_image_count == 18932);

  // Independent re-derivation with Eigen products of padded matrices.
  Eigen::Matrix4d r0 = Eigen::Matrix4d::Identity(), tr = Eigen::Matrix4d::Identity();
  r0.topLeftCorner<3, 3>() = calib.R0_rect;
  tr.topRows<3>() = calib.Tr_velo_to_cam;
  const Matrix34d chain = calib.P2 * r0 * tr;
  std::vector<double> nearest(kWidth * kHeight, INFINITY);
  size_t in_image = 0;
  for (size_t i = 0; i < cloud.size(); ++i) {
    const Eigen::Vector4d p(cloud.x(i), cloud.y(i), cloud.z(i), 1);
    const double cam_z = (r0 * tr * p)(2);
    const Eigen::Vector3d h = chain * p;
    const double u = h(0) / h(2), v = h(1) / h(2);
    if (cam_z <= 0.1 || u < 0 || v < 0 || u >= kWidth || v >= kHeight) continue;
    ++in_image;
    double& best = nearest[int(v) * kWidth + int(u)];
    best = std::min(best, cam_z);
  }
  CHECK(in_image == points.in_image_count);
  const size_t occupied = std::count_if(nearest.begin(), nearest.end(), [](double d) { return std::isfinite(d); });
  REQUIRE(points.size() == occupied);  // one point per occupied pixel (18926 here)
  CHECK(points.size() == 18926);
  std::set<int> pixels;
  for (size_t i = 0; i < points.size(); ++i) {
    const int x = int(points.u[i]), y = int(points.v[i]);
    REQUIRE(points.pixel[i] == y * kWidth + x);
    REQUIRE(points.cam_z[i] > kMinCameraDepth);
    REQUIRE(points.cam_z[i] == Approx(nearest[points.pixel[i]]).epsilon(1e-6));
    REQUIRE(points.velo_z[i] == cloud.z(points.point_index[i]));
    pixels.insert(points.pixel[i]);
  }
  CHECK(pixels.size() == points.size());
}

TEST_CASE("data: projection drops points behind or too close to the camera and keeps the nearest", "[data][projection]") {
  const Calib calib = simple_calib();
  PointCloud cloud;
  cloud.xyzi = {10, 0, 0, 0.1f,    // straight ahead: pixel centre-ish (50, 40)
                5, 0, 0, 0.2f,     // same ray, nearer: wins
                -5, 0, 0, 0.3f,    // behind
                0.05f, 0, 0, 0.4f, // closer than 0.1 m
                10, 10, 0, 0.5f};  // u = 50 - 100 = -50: left of the image
  const ProjectedPoints p = project_points(cloud, calib, 100, 80);
  CHECK(p.in_image_count == 2);
  REQUIRE(p.size() == 1);
  CHECK(p.cam_z[0] == Approx(5));
  CHECK(p.intensity[0] == Approx(0.2f));
  CHECK(p.point_index[0] == 1);
  CHECK(p.u[0] == Approx(50));
  CHECK(p.v[0] == Approx(40));
}

TEST_CASE("data: the sweep Delaunay triangulation is Delaunay and agrees with cv::Subdiv2D", "[data][delaunay]") {
  roadfuse::nn::Rng rng(7);
  const size_t n = 2000;
  const std::vector<double> x = uniform(rng, n, 0, 300), y = uniform(rng, n, 0, 120);
  const Triangulation t = delaunay_triangulate(x, y);
  std::vector<cv::Point2f> pts;
  for (size_t i = 0; i < n; ++i) pts.emplace_back(float(x[i]), float(y[i]));
  std::vector<int> hull;
  cv::convexHull(pts, hull);
  REQUIRE(t.triangle_count() == 2 * n - 2 - hull.size());  // Euler: every point used, hull filled

  double area = 0;
  for (size_t k = 0; k < t.triangles.size(); k += 3) {
    const int a = t.triangles[k], b = t.triangles[k + 1], c = t.triangles[k + 2];
    const double cross = (x[b] - x[a]) * (y[c] - y[a]) - (y[b] - y[a]) * (x[c] - x[a]);
    REQUIRE(cross > 0);
    area += 0.5 * cross;
    // Empty circumcircle across every inner edge.
    for (int e = 0; e < 3; ++e) {
      const int twin = t.halfedges[k + e];
      if (twin < 0) continue;
      REQUIRE(t.halfedges[twin] == int(k + e));
      const int opposite = t.triangles[twin - twin % 3 + (twin % 3 + 2) % 3];
      const double adx = x[a] - x[opposite], ady = y[a] - y[opposite], bdx = x[b] - x[opposite],
                   bdy = y[b] - y[opposite], cdx = x[c] - x[opposite], cdy = y[c] - y[opposite];
      const double det = (adx * adx + ady * ady) * (bdx * cdy - cdx * bdy) -
                         (bdx * bdx + bdy * bdy) * (adx * cdy - cdx * ady) +
                         (cdx * cdx + cdy * cdy) * (adx * bdy - bdx * ady);
      REQUIRE(det <= 1e-6);
    }
  }
  std::vector<cv::Point2f> hull_points;
  for (int i : hull) hull_points.push_back(pts[i]);
  CHECK(area == Approx(cv::contourArea(hull_points)).epsilon(1e-4));

  // Oracle: every triangle cv::Subdiv2D reports is one of ours (Subdiv2D may miss a few thin
  // triangles on the hull because its super-triangle is finite).
  cv::Subdiv2D subdiv(cv::Rect(0, 0, 301, 121));
  subdiv.insert(pts);
  std::vector<cv::Vec6f> theirs;
  subdiv.getTriangleList(theirs);
  auto key = [](cv::Point2f a, cv::Point2f b, cv::Point2f c) {
    std::array<std::pair<float, float>, 3> v{{{a.x, a.y}, {b.x, b.y}, {c.x, c.y}}};
    std::sort(v.begin(), v.end());
    return v;
  };
  std::set<std::array<std::pair<float, float>, 3>> ours;
  for (size_t k = 0; k < t.triangles.size(); k += 3)
    ours.insert(key(pts[t.triangles[k]], pts[t.triangles[k + 1]], pts[t.triangles[k + 2]]));
  size_t shared = 0;
  for (const auto& tri : theirs)
    shared += ours.count(key({tri[0], tri[1]}, {tri[2], tri[3]}, {tri[4], tri[5]}));
  CHECK(shared == theirs.size());
  CHECK(theirs.size() >= t.triangle_count() * 99 / 100);

  // Degenerate inputs.
  CHECK(delaunay_triangulate({0, 1, 2}, {0, 1, 2}).triangle_count() == 0);
  CHECK(delaunay_triangulate({0, 1}, {0, 1}).triangle_count() == 0);
  CHECK(delaunay_triangulate({0, 1, 0, 0, 1}, {0, 0, 1, 0, 0}).triangle_count() == 1);
}

TEST_CASE("data: linear interpolation reproduces a linear function exactly inside the hull", "[data][interpolation]") {
  roadfuse::nn::Rng rng(11);
  const int width = 160, height = 90;
  const size_t n = 400;
  const std::vector<double> xd = uniform(rng, n, 10, 150), yd = uniform(rng, n, 20, 85);
  std::vector<float> u(xd.begin(), xd.end()), v(yd.begin(), yd.end()), f(n), g(n);
  auto plane_f = [](double x, double y) { return 0.5 * x - 0.25 * y + 3; };
  auto plane_g = [](double x, double y) { return -0.02 * x + 0.1 * y - 1; };
  for (size_t i = 0; i < n; ++i) f[i] = float(plane_f(u[i], v[i])), g[i] = float(plane_g(u[i], v[i]));
  std::vector<cv::Mat> out;
  cv::Mat inside;
  interpolate_linear(u, v, {&f, &g}, width, height, out, inside);
  REQUIRE(out.size() == 2);

  std::vector<cv::Point2f> pts;
  for (size_t i = 0; i < n; ++i) pts.emplace_back(u[i], v[i]);
  std::vector<cv::Point2f> hull;
  cv::convexHull(pts, hull);
  int checked = 0;
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const double xc = x + 0.5, yc = y + 0.5;  // pixel centres
      const double distance = cv::pointPolygonTest(hull, cv::Point2f(float(xc), float(yc)), true);
      if (distance > 1e-3) {
        REQUIRE(inside.at<uint8_t>(y, x) == 1);
        REQUIRE(out[0].at<float>(y, x) == Approx(plane_f(xc, yc)).margin(1e-4));
        REQUIRE(out[1].at<float>(y, x) == Approx(plane_g(xc, yc)).margin(1e-4));
        ++checked;
      } else if (distance < -1e-3) {
        REQUIRE(inside.at<uint8_t>(y, x) == 0);
        REQUIRE(std::isnan(out[0].at<float>(y, x)));
      }
    }
  CHECK(checked > 5000);
}

TEST_CASE("data: outside the hull maps take the nearest inside value of their column", "[data][interpolation]") {
  cv::Mat map(6, 4, CV_32F, cv::Scalar(NAN));
  cv::Mat inside = cv::Mat::zeros(6, 4, CV_8U);
  // Column 1: rows 2..3 inside; column 2: row 4 inside; columns 0 and 3: nothing.
  map.at<float>(2, 1) = 1, map.at<float>(3, 1) = 2, map.at<float>(4, 2) = 7;
  inside.at<uint8_t>(2, 1) = inside.at<uint8_t>(3, 1) = inside.at<uint8_t>(4, 2) = 1;
  fill_outside_hull(map, inside);
  const float expected[6][4] = {{1, 1, 7, 7}, {1, 1, 7, 7}, {1, 1, 7, 7},
                                {2, 2, 7, 7}, {2, 2, 7, 7}, {2, 2, 7, 7}};
  for (int y = 0; y < 6; ++y)
    for (int x = 0; x < 4; ++x) CHECK(map.at<float>(y, x) == expected[y][x]);
}

TEST_CASE("data: ADI is 0 on a flat plane, large at a step, and matches the reference", "[data][adi]") {
  const int width = 40, height = 30;
  cv::Mat valid = cv::Mat::ones(height, width, CV_8U);
  cv::Mat flat(height, width, CV_32F, cv::Scalar(-1.7));
  CHECK(cv::countNonZero(altitude_difference_image(flat, valid, 3)) == 0);

  // A tilted plane z = a x: away from the border every pixel sees the same window.
  cv::Mat tilted(height, width, CV_32F);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) tilted.at<float>(y, x) = 0.01f * x;
  double expected = 0;
  for (int dy = -3; dy <= 3; ++dy)
    for (int dx = -3; dx <= 3; ++dx)
      if (dx || dy) expected += 0.01 * std::abs(dx) / std::hypot(dx, dy);
  expected /= 48;
  CHECK(altitude_difference_image(tilted, valid, 3).at<float>(15, 20) == Approx(expected).epsilon(1e-5));

  // A 0.15 m curb at x = 20: a neighbour across the step contributes 0.15 / distance.
  cv::Mat step(height, width, CV_32F, cv::Scalar(0));
  step(cv::Rect(20, 0, width - 20, height)).setTo(0.15);
  const cv::Mat adi = altitude_difference_image(step, valid, 3);
  double at_step = 0;  // pixel (19, 15): neighbours with dx >= 1 are across the step
  for (int dy = -3; dy <= 3; ++dy)
    for (int dx = 1; dx <= 3; ++dx) at_step += 0.15 / std::hypot(dx, dy);
  CHECK(adi.at<float>(15, 19) == Approx(at_step / 48).epsilon(1e-5));
  CHECK(adi.at<float>(15, 19) > 0.02f);
  CHECK(adi.at<float>(15, 10) == 0.0f);
  CHECK(adi.at<float>(15, 30) == 0.0f);

  // Random heights and a random validity mask, r = 1..4, including borders: fast == reference.
  roadfuse::nn::Rng rng(5);
  cv::Mat random_alt(height, width, CV_32F), random_valid(height, width, CV_8U);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      random_alt.at<float>(y, x) = float(rng.uniform() * 4 - 2);
      random_valid.at<uint8_t>(y, x) = rng.uniform() < 0.7 ? 1 : 0;
      if (!random_valid.at<uint8_t>(y, x) && x % 3 == 0) random_alt.at<float>(y, x) = NAN;
    }
  for (int radius = 1; radius <= 4; ++radius) {
    const cv::Mat fast = altitude_difference_image(random_alt, random_valid, radius);
    const cv::Mat reference = altitude_difference_image_reference(random_alt, random_valid, radius);
    for (int y = 0; y < height; ++y)
      for (int x = 0; x < width; ++x) {
        REQUIRE(fast.at<float>(y, x) == Approx(reference.at<float>(y, x)).margin(1e-5));
        if (!random_valid.at<uint8_t>(y, x)) REQUIRE(fast.at<float>(y, x) == 0.0f);
      }
  }
  REQUIRE_THROWS(altitude_difference_image(flat, valid, 0));
}

TEST_CASE("data: um_000000 ALT on GT road pixels lies on the Tr_cam_to_road plane", "[data][lidar_images]") {
  const Calib calib = read_calib(kRoadCalib);
  const PointCloud cloud = read_velodyne_bin(kRoadBin);
  cv::Mat road, gt_valid;
  read_road_gt(kRoadGt, road, gt_valid);
  const LidarImages images = make_lidar_images(cloud, calib, kWidth, kHeight);
  REQUIRE(images.alt.size() == cv::Size(kWidth, kHeight));

  Eigen::Matrix4d to_road = Eigen::Matrix4d::Identity();
  to_road.topRows<3>() = *calib.Tr_cam_to_road;
  const Eigen::Matrix4d velo_to_road = to_road * calib.velo_to_rect_cam();

  // Sparse points on road pixels: their height above the road plane. SOURCE.md's 0.085 m is
  // reproduced when Tr_cam_to_road is applied to the unrectified camera frame (no R0_rect);
  // through the rectified camera frame (the chain used everywhere here) it is 0.057 m.
  Eigen::Matrix4d unrectified_to_road = Eigen::Matrix4d::Identity();
  unrectified_to_road.topRows<3>() = calib.Tr_velo_to_cam;
  unrectified_to_road = to_road * unrectified_to_road;
  std::vector<double> height_rectified, height_unrectified;
  for (size_t i = 0; i < images.points.size(); ++i) {
    if (!road.data[images.points.pixel[i]]) continue;
    const int k = images.points.point_index[i];
    const Eigen::Vector4d p(cloud.x(k), cloud.y(k), cloud.z(k), 1);
    height_rectified.push_back(std::abs((velo_to_road * p)(1)));
    height_unrectified.push_back(std::abs((unrectified_to_road * p)(1)));
  }
  REQUIRE(height_rectified.size() > 4000);
  CHECK(median(height_unrectified) == Approx(0.085).margin(0.002));
  CHECK(median(height_rectified) < 0.1);

  // Dense ALT: reconstruct each road pixel's 3-D point from the depth map, then compare its
  // ALT with the plane's velodyne z at that (x, y).
  // Plane y_road = 0 in velodyne coordinates: n . X + d = 0 with n, d from row 1 of velo_to_road.
  const Eigen::Vector4d plane = velo_to_road.row(1).transpose();
  const Eigen::Matrix4d cam_to_velo = calib.velo_to_rect_cam().inverse();
  const Matrix34d& P2 = calib.P2;
  std::vector<double> alt_error;
  for (int y = 0; y < kHeight; ++y)
    for (int x = 0; x < kWidth; ++x) {
      if (!road.at<uint8_t>(y, x) || !images.valid.at<uint8_t>(y, x)) continue;
      const double z = images.depth.at<float>(y, x), u = x + 0.5, v = y + 0.5;
      const double w = z + P2(2, 3);
      const Eigen::Vector4d cam((u * w - P2(0, 2) * z - P2(0, 3)) / P2(0, 0),
                                (v * w - P2(1, 2) * z - P2(1, 3)) / P2(1, 1), z, 1);
      const Eigen::Vector4d velo = cam_to_velo * cam;
      const double plane_z = -(plane(0) * velo(0) + plane(1) * velo(1) + plane(3)) / plane(2);
      alt_error.push_back(std::abs(images.alt.at<float>(y, x) - plane_z));
    }
  REQUIRE(alt_error.size() > 30000);
  CHECK(median(alt_error) < 0.2);
  CHECK(median(alt_error) > 0.0);
}

TEST_CASE("data: lidar images of um_000000 are consistent with their points", "[data][lidar_images]") {
  const Calib calib = read_calib(kRoadCalib);
  const PointCloud cloud = read_velodyne_bin(kRoadBin);
  const LidarImages images = make_lidar_images(cloud, calib, kWidth, kHeight);
  const int pixels = kWidth * kHeight;
  int sparse_points = 0;
  for (int i = 0; i < pixels; ++i) sparse_points += std::isnan(images.sparse_alt.ptr<float>(0)[i]) ? 0 : 1;
  CHECK(sparse_points == 18926);
  for (const cv::Mat* m : {&images.alt, &images.adi, &images.depth, &images.intensity}) {
    REQUIRE(m->type() == CV_32F);
    REQUIRE(cv::checkRange(*m));  // finite everywhere, outside the hull too
  }
  const int inside = cv::countNonZero(images.valid);
  CHECK(inside > pixels / 2);
  CHECK(inside < pixels);
  // The top row is above the highest beam: outside, filled from below in each column, ADI 0.
  CHECK(cv::countNonZero(images.valid.row(0)) == 0);
  for (int x = 0; x < kWidth; x += 97) {
    int top = 0;
    while (top < kHeight && !images.valid.at<uint8_t>(top, x)) ++top;
    if (top == kHeight) continue;
    CHECK(images.alt.at<float>(0, x) == images.alt.at<float>(top, x));
    CHECK(images.depth.at<float>(0, x) == images.depth.at<float>(top, x));
    CHECK(images.adi.at<float>(0, x) == 0.0f);
  }
  // Interpolation passes through the points: at a point's pixel the dense value is close to it.
  std::vector<double> depth_gap;
  for (size_t i = 0; i < images.points.size(); ++i)
    depth_gap.push_back(std::abs(images.depth.ptr<float>(0)[images.points.pixel[i]] - images.points.cam_z[i]) /
                        images.points.cam_z[i]);
  CHECK(median(depth_gap) < 0.01);
  double min_depth, max_depth;
  cv::minMaxLoc(images.depth, &min_depth, &max_depth);
  CHECK(min_depth > kMinCameraDepth);
  CHECK(max_depth < 120);

  // The low-percentile ALT clip raises everything below the 5th percentile of the points' z.
  LidarImageOptions clip;
  clip.alt_clip_percentile = 5;
  const LidarImages clipped = make_lidar_images(cloud, calib, kWidth, kHeight, clip);
  std::vector<float> z = images.points.velo_z;
  std::sort(z.begin(), z.end());
  const float floor_z = z[size_t(std::floor(0.05 * (z.size() - 1)))];
  double min_alt, min_clipped;
  cv::minMaxLoc(images.alt, &min_alt);
  cv::minMaxLoc(clipped.alt, &min_clipped);
  CHECK(min_alt < floor_z);
  CHECK(min_clipped == Approx(floor_z));
  CHECK(cv::norm(clipped.depth, images.depth, cv::NORM_INF) == 0);
  clip.alt_clip_percentile = 101;
  REQUIRE_THROWS(make_lidar_images(cloud, calib, kWidth, kHeight, clip));

  // Deterministic: a second run is bit-identical.
  const LidarImages again = make_lidar_images(cloud, calib, kWidth, kHeight);
  CHECK(cv::norm(again.alt, images.alt, cv::NORM_INF) == 0);
  CHECK(cv::norm(again.adi, images.adi, cv::NORM_INF) == 0);
}

TEST_CASE("data: the maps asked for are the same as when every map is made", "[data][lidar_images]") {
  const Calib calib = read_calib(kRoadCalib);
  const PointCloud cloud = read_velodyne_bin(kRoadBin);
  const LidarImages all = make_lidar_images(cloud, calib, kWidth, kHeight);
  auto same = [](const cv::Mat& a, const cv::Mat& b) {
    return a.size() == b.size() && a.type() == b.type() && std::memcmp(a.data, b.data, a.total() * a.elemSize()) == 0;
  };
  // ADI alone (an RGB+ADI model): the ALT it needs comes along, depth and intensity are not made.
  const LidarMaps adi_only = LidarMaps::for_inputs({"rgb", "adi"});
  CHECK(adi_only.adi);
  CHECK_FALSE(adi_only.alt);
  const LidarImages adi = make_lidar_images(cloud, calib, kWidth, kHeight, {}, adi_only);
  CHECK(same(adi.adi, all.adi));
  CHECK(same(adi.alt, all.alt));
  CHECK(same(adi.valid, all.valid));
  CHECK(adi.depth.empty());
  CHECK(adi.intensity.empty());
  const LidarImages depth = make_lidar_images(cloud, calib, kWidth, kHeight, {}, LidarMaps::for_inputs({"depth", "intensity"}));
  CHECK(same(depth.depth, all.depth));
  CHECK(same(depth.intensity, all.intensity));
  CHECK(depth.alt.empty());
  CHECK(depth.adi.empty());
  // load_frame hands over only those, and without ground truth when asked.
  LoadOptions load;
  load.ground_truth = false;
  load.maps = adi_only;
  const Frame frame = load_frame(kKitti, "training", "um_000000", {}, load);
  CHECK(frame.lidar.count("adi") == 1);
  CHECK(frame.lidar.count("depth") == 0);
  CHECK(frame.road.empty());
  CHECK(same(frame.lidar.at("adi"), all.adi));
  CHECK_FALSE(load_frame(kKitti, "training", "um_000000").road.empty());
}

TEST_CASE("data: object frame with real intensity gives an intensity image in [0, 1]", "[data][lidar_images]") {
  const Calib calib = read_calib(kKitti + "/object_extra/training/calib/000000.txt");
  const PointCloud cloud = read_velodyne_bin(kKitti + "/object_extra/training/velodyne/000000.bin");
  const LidarImages images = make_lidar_images(cloud, calib, 1224, 370);
  double lo, hi;
  cv::minMaxLoc(images.intensity, &lo, &hi);
  CHECK(lo >= 0.0);
  CHECK(hi <= 0.99 + 1e-6);
  CHECK(hi > 0.3);
  CHECK(images.points.size() > 10000);
}

TEST_CASE("data: normalize_modality maps raw units to the documented ranges", "[data][normalize]") {
  cv::Mat raw = (cv::Mat_<float>(1, 3) << -3.0f, 0.0f, 3.0f);
  cv::Mat alt = normalize_modality("alt", raw);
  CHECK(alt.at<float>(0, 0) == Approx(0.0).margin(1e-6));
  CHECK(alt.at<float>(0, 1) == Approx(0.5));
  CHECK(alt.at<float>(0, 2) == Approx(1.0));
  cv::Mat adi = normalize_modality("adi", (cv::Mat_<float>(1, 3) << 0.0f, 0.1f, 0.5f));
  CHECK(adi.at<float>(0, 1) == Approx(0.5));
  CHECK(adi.at<float>(0, 2) == Approx(1.0));
  CHECK(normalize_modality("depth", (cv::Mat_<float>(1, 1) << 40.0f)).at<float>(0, 0) == Approx(0.5));
  CHECK(normalize_modality("intensity", (cv::Mat_<float>(1, 1) << 0.25f)).at<float>(0, 0) == Approx(0.25));
  cv::Mat bgr(1, 1, CV_8UC3, cv::Scalar(255, 0, 51));  // B = 255, R = 51
  cv::Mat rgb = normalize_modality("rgb", bgr);
  REQUIRE(rgb.type() == CV_32FC3);
  CHECK(rgb.at<cv::Vec3f>(0, 0)[0] == Approx(0.2));
  CHECK(rgb.at<cv::Vec3f>(0, 0)[2] == Approx(1.0));
  REQUIRE_THROWS_WITH(normalize_modality("lidar", raw), Catch::Contains("'lidar'"));
  REQUIRE_THROWS_WITH(normalize_modality("rgb", raw), Catch::Contains("rgb"));
}

TEST_CASE("data: adi_scale \"log\" maps the ADI by ln(1 + adi / 2 mm) / ln(101), saturating at 0.2 m/px", "[data][normalize]") {
  LidarImageOptions log;
  log.adi_scale = "log";
  // 0, 1.2 mm (road), 7.2 mm (beside the road), 0.2 m (the saturation of both scales), 0.5 m.
  const cv::Mat raw = (cv::Mat_<float>(1, 5) << 0.0f, 0.0012f, 0.0072f, 0.2f, 0.5f);
  const cv::Mat adi = normalize_modality("adi", raw, log);
  REQUIRE(adi.type() == CV_32F);
  CHECK(adi.at<float>(0, 0) == 0.0f);
  CHECK(adi.at<float>(0, 1) == Approx(std::log(1.6) / std::log(101.0)).epsilon(1e-5));
  CHECK(adi.at<float>(0, 2) == Approx(std::log(4.6) / std::log(101.0)).epsilon(1e-5));
  CHECK(adi.at<float>(0, 3) == Approx(1.0).epsilon(1e-6));
  CHECK(adi.at<float>(0, 4) == 1.0f);
  // What it is for: road (1.2 mm) and beside the road (7.2 mm) are 0.03 apart on "linear" and
  // 0.23 apart on "log", the scale of the RGB channels' contrasts.
  const cv::Mat linear = normalize_modality("adi", raw);
  CHECK(linear.at<float>(0, 2) - linear.at<float>(0, 1) == Approx(0.03).epsilon(1e-4));
  CHECK(adi.at<float>(0, 2) - adi.at<float>(0, 1) > 0.2);
  // Monotonic, so no ADI order changes.
  const cv::Mat ramp = (cv::Mat_<float>(1, 6) << 0.0f, 1e-4f, 1e-3f, 1e-2f, 0.1f, 0.19f);
  const cv::Mat ramp_log = normalize_modality("adi", ramp, log);
  for (int i = 1; i < ramp.cols; ++i) CHECK(ramp_log.at<float>(0, i) > ramp_log.at<float>(0, i - 1));
  // Only the ADI reads the option.
  const cv::Mat alt = (cv::Mat_<float>(1, 2) << -1.0f, 0.5f);
  CHECK(cv::norm(normalize_modality("alt", alt, log), normalize_modality("alt", alt), cv::NORM_INF) == 0);
  LidarImageOptions bad;
  bad.adi_scale = "sqrt";
  REQUIRE_THROWS_WITH(normalize_modality("adi", raw, bad), Catch::Contains("sqrt"));
}

TEST_CASE("data: npy files round-trip and have NumPy's v1.0 header", "[data][npy]") {
  const fs::path dir = fresh_dir("data_npy");
  cv::Mat f(3, 5, CV_32F);
  for (int i = 0; i < 15; ++i) f.ptr<float>(0)[i] = i * 0.5f - 2;
  f.at<float>(1, 1) = NAN;
  const std::string f_path = (dir / "f.npy").string();
  write_npy(f_path, f);
  const std::string bytes = roadfuse::nn::read_file(f_path);
  REQUIRE(bytes.substr(0, 6) == "\x93NUMPY");
  CHECK(bytes[6] == 1);
  CHECK(bytes[7] == 0);
  const size_t header_len = uint8_t(bytes[8]) | (uint8_t(bytes[9]) << 8);
  CHECK((10 + header_len) % 64 == 0);
  CHECK(bytes.size() == 10 + header_len + 15 * 4);
  const std::string dict = bytes.substr(10, header_len);
  CHECK(dict.rfind("{'descr': '<f4', 'fortran_order': False, 'shape': (3, 5), }", 0) == 0);
  CHECK(dict.back() == '\n');
  float first;
  std::memcpy(&first, bytes.data() + 10 + header_len, 4);
  CHECK(first == -2.0f);
  const cv::Mat f_back = read_npy(f_path);
  REQUIRE(f_back.type() == CV_32F);
  REQUIRE(f_back.size() == f.size());
  CHECK(std::isnan(f_back.at<float>(1, 1)));
  CHECK(f_back.at<float>(2, 4) == f.at<float>(2, 4));

  // A non-contiguous uint8 view is written in C order.
  cv::Mat big(10, 10, CV_8U);
  for (int i = 0; i < 100; ++i) big.data[i] = uint8_t(i);
  const cv::Mat roi = big(cv::Rect(2, 3, 4, 2));
  const std::string u_path = (dir / "u.npy").string();
  write_npy(u_path, roi);
  const std::string u_bytes = roadfuse::nn::read_file(u_path);
  CHECK(u_bytes.find("'descr': '|u1'") != std::string::npos);
  CHECK(u_bytes.find("'shape': (2, 4)") != std::string::npos);
  const cv::Mat u_back = read_npy(u_path);
  REQUIRE(u_back.type() == CV_8U);
  CHECK(cv::norm(u_back, roi, cv::NORM_INF) == 0);

  REQUIRE_THROWS_WITH(write_npy((dir / "bad.npy").string(), cv::Mat(2, 2, CV_16U)), Catch::Contains("bad.npy"));
  roadfuse::nn::write_file_atomic((dir / "junk.npy").string(), "not numpy");
  REQUIRE_THROWS_WITH(read_npy((dir / "junk.npy").string()), Catch::Contains("junk.npy"));
}

TEST_CASE("data: maps on the network's grid come from the points at their scaled image coordinates", "[data][lidar_images]") {
  const Calib calib = read_calib(kRoadCalib);
  const PointCloud cloud = read_velodyne_bin(kRoadBin);
  const LidarImages full = make_lidar_images(cloud, calib, kWidth, kHeight);
  LidarImageOptions on_grid;
  on_grid.resolution = "network";
  on_grid.grid_width = 416;
  on_grid.grid_height = 128;
  const LidarImages net = make_lidar_images(cloud, calib, kWidth, kHeight, on_grid);
  for (const cv::Mat* m : {&net.alt, &net.adi, &net.depth, &net.intensity, &net.valid, &net.sparse_alt})
    REQUIRE(m->size() == cv::Size(416, 128));
  // The same points fall inside the image; each kept one sits at its image (u, v) times grid / image.
  CHECK(net.points.in_image_count == full.points.in_image_count);
  const double sx = 416.0 / kWidth, sy = 128.0 / kHeight;
  std::vector<int> full_of_point(cloud.size(), -1);
  for (size_t i = 0; i < full.points.size(); ++i) full_of_point[full.points.point_index[i]] = static_cast<int>(i);
  size_t shared = 0;
  double worst = 0;
  for (size_t i = 0; i < net.points.size(); ++i) {
    const int j = full_of_point[net.points.point_index[i]];
    if (j < 0) continue;
    ++shared;
    worst = std::max({worst, std::abs(net.points.u[i] - full.points.u[j] * sx),
                      std::abs(net.points.v[i] - full.points.v[j] * sy)});
  }
  CHECK(shared > 5000);
  CHECK(worst < 1e-3);  // float rounding of both coordinates
  // Fewer points survive the coarser z-buffer; the maps still cover the same part of the scene.
  CHECK(net.points.size() < full.points.size());
  cv::Mat shrunk_alt, shrunk_valid;
  cv::resize(full.alt, shrunk_alt, net.alt.size(), 0, 0, cv::INTER_AREA);
  cv::resize(full.valid, shrunk_valid, net.alt.size(), 0, 0, cv::INTER_NEAREST_EXACT);
  std::vector<double> diff;
  for (int y = 0; y < 128; ++y)
    for (int x = 0; x < 416; ++x)
      if (net.valid.at<uint8_t>(y, x) && shrunk_valid.at<uint8_t>(y, x))
        diff.push_back(std::abs(net.alt.at<float>(y, x) - shrunk_alt.at<float>(y, x)));
  REQUIRE(diff.size() > 10000);
  CHECK(median(diff) < 0.01);  // metres: the same surfaces, sampled coarser
  const double valid_share = cv::countNonZero(net.valid) / double(net.valid.total());
  CHECK(std::abs(valid_share - cv::countNonZero(full.valid) / double(full.valid.total())) < 0.01);
  // The ADI is the coarse grid's own: larger per pixel (a grid pixel spans three image pixels).
  CHECK(cv::mean(net.adi, net.valid)[0] > 1.5 * cv::mean(full.adi, full.valid)[0]);
  // A grid the image's size gives the image's maps, bit for bit.
  on_grid.grid_width = kWidth;
  on_grid.grid_height = kHeight;
  const LidarImages same = make_lidar_images(cloud, calib, kWidth, kHeight, on_grid);
  CHECK(cv::norm(same.adi, full.adi, cv::NORM_INF) == 0);
  CHECK(cv::norm(same.alt, full.alt, cv::NORM_INF) == 0);
}

TEST_CASE("data: resolution \"network\" needs its grid, and an unknown resolution is an error", "[data][lidar_images]") {
  const Calib calib = read_calib(kRoadCalib);
  const PointCloud cloud = read_velodyne_bin(kRoadBin);
  LidarImageOptions o;
  o.resolution = "network";
  REQUIRE_THROWS_WITH(make_lidar_images(cloud, calib, kWidth, kHeight, o), Catch::Contains("lidar_image_options"));
  o.resolution = "half";
  REQUIRE_THROWS_WITH(make_lidar_images(cloud, calib, kWidth, kHeight, o), Catch::Contains("\"half\""));
  // The key that groups loaders tells the grids apart.
  LidarImageOptions a, b;
  a.resolution = b.resolution = "network";
  a.grid_width = b.grid_width = 416;
  a.grid_height = 128;
  b.grid_height = 125;
  CHECK(lidar_images_key(a) != lidar_images_key(b));
  b.grid_height = 128;
  CHECK(lidar_images_key(a) == lidar_images_key(b));
  CHECK(lidar_images_key(a) != lidar_images_key(LidarImageOptions{}));
}
