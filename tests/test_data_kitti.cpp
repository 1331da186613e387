// KITTI road readers: calib, velodyne .bin, PCD, ground truth, images and the folder layout,
// on the real um_000000 frame and one KITTI object frame (tests/data/kitti, see NOTICE.md).
#include <catch2/catch.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include "data/calib.h"
#include "data/kitti.h"
#include "data/lidar_images.h"
#include "data/pointcloud.h"
#include "nn/atomic_file.h"
#include "tests/test_helpers.h"

using namespace roadfuse::data;
using namespace roadfuse::test;
namespace fs = std::filesystem;

namespace {

const std::string kObjectCalib = kKitti + "/object_extra/training/calib/000000.txt";
const std::string kObjectBin = kKitti + "/object_extra/training/velodyne/000000.bin";
const std::string kRoadPcd = kKitti + "/extras/um_000000.pcd";

// The road calib with one line replaced (or removed when replacement is empty).
std::string edited_calib(const std::string& key, const std::string& replacement) {
  std::istringstream in(roadfuse::nn::read_file(kRoadCalib));
  std::string out, line;
  while (std::getline(in, line)) {
    if (line.rfind(key + ":", 0) == 0) {
      if (!replacement.empty()) out += replacement + "\n";
    } else {
      out += line + "\n";
    }
  }
  return out;
}

}  // namespace

TEST_CASE("data: calib parses the road and object calib files", "[data][calib]") {
  const Calib road = read_calib(kRoadCalib);
  CHECK(road.P2(0, 0) == Approx(721.5377));
  CHECK(road.P2(0, 2) == Approx(609.5593));
  CHECK(road.P2(0, 3) == Approx(44.85728));
  CHECK(road.P2(2, 3) == Approx(2.745884e-03));
  CHECK(road.P1(0, 3) == Approx(-387.5744));
  CHECK(road.R0_rect(0, 1) == Approx(9.837760e-03));
  CHECK(road.R0_rect(2, 2) == Approx(9.999631e-01));
  CHECK(road.Tr_velo_to_cam(1, 3) == Approx(-7.631618e-02));
  CHECK(road.Tr_velo_to_cam(2, 0) == Approx(9.998621e-01));
  CHECK(road.Tr_imu_to_velo(0, 3) == Approx(-8.086759e-01));
  REQUIRE(road.Tr_cam_to_road.has_value());
  CHECK((*road.Tr_cam_to_road)(1, 3) == Approx(-1.597134401910));

  // The composed chain: P2 * R0_rect(4x4) * Tr_velo_to_cam(4x4).
  Eigen::Matrix4d r0 = Eigen::Matrix4d::Identity(), tr = Eigen::Matrix4d::Identity();
  r0.topLeftCorner<3, 3>() = road.R0_rect;
  tr.topRows<3>() = road.Tr_velo_to_cam;
  CHECK((road.velo_to_image() - road.P2 * r0 * tr).norm() < 1e-9);
  CHECK((road.velo_to_rect_cam() - r0 * tr).norm() < 1e-12);

  const Calib object = read_calib(kObjectCalib);
  CHECK_FALSE(object.Tr_cam_to_road.has_value());
  CHECK(object.P2(0, 3) == Approx(45.75831));
  CHECK(object.Tr_velo_to_cam(2, 3) == Approx(-3.321029e-01));
}

TEST_CASE("data: calib write/read round trip with and without Tr_cam_to_road", "[data][calib]") {
  const std::string dir = fresh_dir("data_kitti_calib_roundtrip");
  for (const std::string& source : {kRoadCalib, kObjectCalib}) {
    const Calib original = read_calib(source);
    const std::string path = dir + "/calib.txt";
    write_calib(path, original);
    const Calib back = read_calib(path);
    CHECK((back.P0 - original.P0).norm() < 1e-9);
    CHECK((back.P2 - original.P2).norm() < 1e-9);
    CHECK((back.P3 - original.P3).norm() < 1e-9);
    CHECK((back.R0_rect - original.R0_rect).norm() < 1e-12);
    CHECK((back.Tr_velo_to_cam - original.Tr_velo_to_cam).norm() < 1e-12);
    CHECK((back.Tr_imu_to_velo - original.Tr_imu_to_velo).norm() < 1e-12);
    REQUIRE(back.Tr_cam_to_road.has_value() == original.Tr_cam_to_road.has_value());
    if (back.Tr_cam_to_road) CHECK((*back.Tr_cam_to_road - *original.Tr_cam_to_road).norm() < 1e-12);
  }
}

TEST_CASE("data: calib errors name the file and the key", "[data][calib][errors]") {
  const std::string dir = fresh_dir("data_kitti_calib_errors");
  const std::string missing = dir + "/missing_p2.txt";
  write_text(missing, edited_calib("P2", ""));
  REQUIRE_THROWS_WITH(read_calib(missing), Catch::Contains(missing) && Catch::Contains("missing key 'P2'"));

  const std::string short_key = dir + "/short_tr.txt";
  write_text(short_key, edited_calib("Tr_velo_to_cam", "Tr_velo_to_cam: 1 0 0 0 0 1 0 0 0 0 1"));
  REQUIRE_THROWS_WITH(read_calib(short_key),
                      Catch::Contains(short_key) && Catch::Contains("'Tr_velo_to_cam'") &&
                          Catch::Contains("expected 12 values, got 11"));

  const std::string short_road = dir + "/short_road.txt";
  write_text(short_road, edited_calib("Tr_cam_to_road", "Tr_cam_to_road: 1 2 3"));
  REQUIRE_THROWS_WITH(read_calib(short_road),
                      Catch::Contains(short_road) && Catch::Contains("'Tr_cam_to_road'"));

  const std::string bad_number = dir + "/bad_number.txt";
  write_text(bad_number, edited_calib("R0_rect", "R0_rect: 1 0 0 0 1 0 0 0 x1"));
  REQUIRE_THROWS_WITH(read_calib(bad_number),
                      Catch::Contains(bad_number) && Catch::Contains("'R0_rect'") && Catch::Contains("x1"));

  REQUIRE_THROWS_WITH(read_calib(dir + "/nope.txt"), Catch::Contains(dir + "/nope.txt"));
}

TEST_CASE("data: velodyne .bin reads KITTI scans and rejects truncated files", "[data][pointcloud]") {
  const PointCloud road = read_velodyne_bin(kRoadBin);
  REQUIRE(road.size() == 121238);
  for (size_t i = 0; i < road.size(); ++i) REQUIRE(road.intensity(i) == 0.0f);  // derived file, i = 0

  const PointCloud object = read_velodyne_bin(kObjectBin);
  REQUIRE(object.size() == 115384);
  float min_i = 1, max_i = 0;
  for (size_t i = 0; i < object.size(); ++i) {
    min_i = std::min(min_i, object.intensity(i));
    max_i = std::max(max_i, object.intensity(i));
  }
  CHECK(min_i >= 0.0f);
  CHECK(max_i <= 0.99f + 1e-6f);
  CHECK(max_i > 0.5f);

  const std::string dir = fresh_dir("data_kitti_bin");
  const std::string copy = dir + "/copy.bin";
  write_velodyne_bin(copy, object);
  CHECK(read_point_cloud(copy).xyzi == object.xyzi);

  const std::string truncated = dir + "/truncated.bin";
  const std::string bytes = roadfuse::nn::read_file(kObjectBin);
  write_text(truncated, bytes.substr(0, bytes.size() - 5));
  REQUIRE_THROWS_WITH(read_velodyne_bin(truncated),
                      Catch::Contains(truncated) && Catch::Contains("not a multiple of 16"));
  REQUIRE_THROWS_WITH(read_point_cloud(dir + "/scan.xyz"), Catch::Contains("scan.xyz"));
}

TEST_CASE("data: binary PCD of um_000000 equals the .bin's xyz", "[data][pointcloud][pcd]") {
  const PointCloud pcd = read_pcd(kRoadPcd);
  const PointCloud bin = read_velodyne_bin(kRoadBin);
  REQUIRE(pcd.size() == 121238);
  REQUIRE(pcd.size() == bin.size());
  for (size_t i = 0; i < pcd.size(); ++i) {
    REQUIRE(pcd.x(i) == bin.x(i));
    REQUIRE(pcd.y(i) == bin.y(i));
    REQUIRE(pcd.z(i) == bin.z(i));
    REQUIRE(pcd.intensity(i) == 0.0f);  // no intensity field in this PCD
  }
  CHECK(read_point_cloud(kRoadPcd).xyzi == pcd.xyzi);
}

TEST_CASE("data: ASCII and binary PCD with any field order, F8 and skipped fields", "[data][pointcloud][pcd]") {
  const std::string dir = fresh_dir("data_kitti_pcd");
  const std::string ascii = dir + "/ascii.pcd";
  write_text(ascii,
             "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
             "FIELDS intensity x rgb y z\nSIZE 4 8 4 4 4\nTYPE F F U F F\nCOUNT 1 1 1 1 1\n"
             "WIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA ascii\n"
             "0.5 1.25 4278190080 -2 3\n0 10 0 20 -1.5\n0.25 -7.5 1 0.125 1e-1\n");
  const PointCloud a = read_pcd(ascii);
  REQUIRE(a.size() == 3);
  CHECK(a.xyzi == std::vector<float>{1.25f, -2, 3, 0.5f, 10, 20, -1.5f, 0, -7.5f, 0.125f, 0.1f, 0.25f});

  // The same points in binary: x as float64, an unrelated uint16 field in between.
  std::string binary =
      "VERSION 0.7\nFIELDS x ring y z intensity\nSIZE 8 2 4 4 4\nTYPE F U F F F\nCOUNT 1 1 1 1 1\n"
      "WIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA binary\n";
  for (size_t i = 0; i < 3; ++i) {
    const double x = a.x(i);
    const uint16_t ring = 7;
    const float y = a.y(i), z = a.z(i), intensity = a.intensity(i);
    binary.append(reinterpret_cast<const char*>(&x), 8);
    binary.append(reinterpret_cast<const char*>(&ring), 2);
    binary.append(reinterpret_cast<const char*>(&y), 4);
    binary.append(reinterpret_cast<const char*>(&z), 4);
    binary.append(reinterpret_cast<const char*>(&intensity), 4);
  }
  const std::string binary_path = dir + "/binary.pcd";
  write_text(binary_path, binary);
  CHECK(read_point_cloud(binary_path).xyzi == a.xyzi);

  const std::string truncated = dir + "/truncated.pcd";
  write_text(truncated, binary.substr(0, binary.size() - 3));
  REQUIRE_THROWS_WITH(read_pcd(truncated), Catch::Contains(truncated) && Catch::Contains("bytes"));

  const std::string compressed = dir + "/compressed.pcd";
  write_text(compressed, "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\n"
                         "POINTS 1\nDATA binary_compressed\n\x01\x02\x03\x04");
  REQUIRE_THROWS_WITH(read_pcd(compressed),
                      Catch::Contains(compressed) && Catch::Contains("binary_compressed"));

  const std::string no_z = dir + "/no_z.pcd";
  write_text(no_z, "FIELDS x y\nSIZE 4 4\nTYPE F F\nCOUNT 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2\n");
  REQUIRE_THROWS_WITH(read_pcd(no_z), Catch::Contains(no_z) && Catch::Contains("'z'"));

  const std::string int_x = dir + "/int_x.pcd";
  write_text(int_x, "FIELDS x y z\nSIZE 4 4 4\nTYPE I F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3\n");
  REQUIRE_THROWS_WITH(read_pcd(int_x), Catch::Contains(int_x) && Catch::Contains("field 'x'"));

  const std::string short_ascii = dir + "/short_ascii.pcd";
  write_text(short_ascii, "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n1 2 3\n4 5\n");
  REQUIRE_THROWS_WITH(read_pcd(short_ascii), Catch::Contains(short_ascii) && Catch::Contains("ascii data"));
}

TEST_CASE("data: road ground truth decodes KITTI's colours", "[data][gt]") {
  cv::Mat road, valid;
  read_road_gt(kRoadGt, road, valid);
  REQUIRE(road.type() == CV_8U);
  REQUIRE(valid.type() == CV_8U);
  REQUIRE(road.size() == cv::Size(1242, 375));
  int n_road = 0, n_non_road = 0, n_invalid = 0, road_but_invalid = 0;
  for (int y = 0; y < road.rows; ++y)
    for (int x = 0; x < road.cols; ++x) {
      const int r = road.at<uint8_t>(y, x), v = valid.at<uint8_t>(y, x);
      REQUIRE((r == 0 || r == 1));
      REQUIRE((v == 0 || v == 1));
      if (!v) ++n_invalid;
      else if (r) ++n_road;
      else ++n_non_road;
      if (r && !v) ++road_but_invalid;
    }
  CHECK(n_road == 61316);
  CHECK(n_non_road == 398964);
  CHECK(n_invalid == 5470);
  CHECK(road_but_invalid == 0);
}

TEST_CASE("data: KITTI's ego-lane ground truth has the road GT's coding, inside its valid area", "[data][gt][lane]") {
  const KittiLayout lanes(kKitti, "training", "lane");
  const std::string lane_gt = kKitti + "/training/gt_image_2/um_lane_000000.png";
  CHECK(lanes.gt_path("um_000000") == lane_gt);
  CHECK(lane_result_name("um_000000") == "um_lane_000000");
  CHECK(result_name("um_000000", "road") == "um_road_000000");
  CHECK(result_name("um_000000", "lane") == "um_lane_000000");
  CHECK(lanes.frame_ids() == std::vector<std::string>{"um_000000"});
  cv::Mat lane, lane_valid, road, valid;
  read_road_gt(lane_gt, lane, lane_valid, "ego-lane ground truth");
  read_road_gt(kRoadGt, road, valid);
  // um_lane_000000: 30843 lane, 429437 not lane, 5470 don't care, the road GT's don't-care area.
  CHECK(cv::countNonZero(lane & lane_valid) == 30843);
  CHECK(cv::countNonZero(~lane & lane_valid & 1) == 429437);
  CHECK(cv::countNonZero(lane_valid == 0) == 5470);
  CHECK(cv::countNonZero(lane_valid != valid) == 0);
  // The lane is (up to the annotation's edge) part of the road: 111 of its pixels are not.
  CHECK(cv::countNonZero(lane & ~road & 1) == 111);
  REQUIRE_THROWS_WITH(KittiLayout(kKitti, "training", "lanes"), Catch::Contains("unknown target 'lanes'"));
  REQUIRE_THROWS_WITH(read_road_gt(kKitti + "/training/gt_image_2/um_lane_000001.png", lane, valid, "ego-lane ground truth"),
                      Catch::Contains("um_lane_000001.png: ego-lane ground truth not found"));
}

TEST_CASE("data: a lane layout lists the um frames only and refuses a dataset without one", "[data][layout][lane]") {
  const std::string root = fresh_dir("data_kitti_lane_layout");
  for (const char* sub : {"image_2", "gt_image_2"}) fs::create_directories(root + "/training/" + sub);
  for (const char* id : {"um_000000", "um_000001", "umm_000000", "uu_000000"})
    write_text(root + "/training/image_2/" + id + ".png", "x");
  CHECK(list_frames(root, "training", "lane") == std::vector<std::string>{"um_000000", "um_000001"});
  CHECK(list_frames(root, "training").size() == 4);
  // A um_lane file without its image is an incomplete frame for the lane task.
  write_text(root + "/training/gt_image_2/um_lane_000002.png", "x");
  REQUIRE_THROWS_WITH(list_frames(root, "training", "lane"),
                      Catch::Contains("image_2/um_000002.png") && Catch::Contains("um_lane_000002.png exists"));
  CHECK(list_frames(root, "training").size() == 4);
  fs::remove(root + "/training/gt_image_2/um_lane_000002.png");
  for (const char* id : {"um_000000", "um_000001"}) fs::remove(root + "/training/image_2/" + id + ".png");
  REQUIRE_THROWS_WITH(list_frames(root, "training", "lane"),
                      Catch::Contains(root + "/training/image_2: no um frame"));
}

TEST_CASE("data: images load as 8-bit BGR; corrupt and missing files name the file", "[data][image][errors]") {
  const cv::Mat image = read_image(kRoadImage);
  REQUIRE(image.type() == CV_8UC3);
  REQUIRE(image.size() == cv::Size(1242, 375));
  CHECK(read_image(kKitti + "/object_extra/training/image_2/000000.png").size() == cv::Size(1224, 370));

  const std::string dir = fresh_dir("data_kitti_corrupt");
  const std::string corrupt = dir + "/um_000000.png";
  write_text(corrupt, roadfuse::nn::read_file(kRoadImage).substr(0, 200));  // header, no data
  REQUIRE_THROWS_WITH(read_image(corrupt), Catch::Contains(corrupt));
  cv::Mat road, valid;
  REQUIRE_THROWS_WITH(read_road_gt(corrupt, road, valid), Catch::Contains(corrupt));
  const std::string garbage = dir + "/garbage.png";
  write_text(garbage, "this is not a png");
  REQUIRE_THROWS_WITH(read_image(garbage), Catch::Contains(garbage));
  REQUIRE_THROWS_WITH(read_image(dir + "/absent.png"), Catch::Contains(dir + "/absent.png"));
}

TEST_CASE("data: KITTI layout lists road frames and builds their paths", "[data][layout]") {
  const KittiLayout layout(kKitti, "training");
  CHECK(layout.frame_ids() == std::vector<std::string>{"um_000000"});
  CHECK(list_frames(kKitti, "training") == std::vector<std::string>{"um_000000"});
  CHECK(layout.gt_path("um_000000") == kRoadGt);
  CHECK(layout.gt_path("umm_000042") == kKitti + "/training/gt_image_2/umm_road_000042.png");
  CHECK(layout.image_path("um_000000") == kRoadImage);
  CHECK(layout.calib_path("um_000000") == kRoadCalib);
  CHECK(layout.velodyne_path("um_000000") == kRoadBin);
  CHECK(layout.has_gt("um_000000"));
  CHECK_FALSE(layout.has_gt("uu_000001"));
  CHECK(frame_category("um_000000") == "um");
  CHECK(frame_category("umm_000012") == "umm");
  CHECK(frame_category("uu_000099") == "uu");
  CHECK(frame_category("000000").empty());
  CHECK(frame_category("um_00000").empty());

  // A .pcd is used when there is no .bin; non-road names in image_2 are not frames.
  const std::string root = fresh_dir("data_kitti_layout_pcd");
  fs::create_directories(root + "/testing/image_2");
  fs::create_directories(root + "/testing/velodyne");
  for (const char* name : {"uu_000003.png", "um_000001.png", "notes.png", "uu_000002.txt"})
    write_text(root + "/testing/image_2/" + name, "x");
  write_text(root + "/testing/velodyne/uu_000003.pcd", "x");
  const KittiLayout testing(root, "testing");
  CHECK(testing.frame_ids() == std::vector<std::string>{"um_000001", "uu_000003"});
  CHECK(testing.velodyne_path("uu_000003") == root + "/testing/velodyne/uu_000003.pcd");
  CHECK(testing.velodyne_path("um_000001") == root + "/testing/velodyne/um_000001.bin");

  REQUIRE_THROWS_WITH(KittiLayout(root, "validation"), Catch::Contains("validation"));
}

TEST_CASE("data: a missing dataset says where KITTI comes from and about roadfuse synth", "[data][layout][errors]") {
  const std::string missing = fresh_dir("data_kitti_missing_root") + "/no_such_dataset";
  // Matchers combined with && keep references to their parts: build them inside each check.
#define EXPECT_WHERE_KITTI_COMES_FROM(expr)                                                 \
  REQUIRE_THROWS_WITH(expr, Catch::Contains(missing) && Catch::Contains("data_road.zip") && \
                                Catch::Contains("data_road_velodyne.zip") &&                \
                                Catch::Contains("roadfuse synth"))
  EXPECT_WHERE_KITTI_COMES_FROM(KittiLayout(missing, "training"));
  EXPECT_WHERE_KITTI_COMES_FROM(list_frames(missing, "testing"));
  EXPECT_WHERE_KITTI_COMES_FROM(load_frame(missing, "training", "um_000000"));
#undef EXPECT_WHERE_KITTI_COMES_FROM
}

TEST_CASE("data: load_frame reads a real frame; an image/GT size mismatch names the file", "[data][frame]") {
  const Frame frame = load_frame(kKitti, "training", "um_000000");
  CHECK(frame.id == "um_000000");
  CHECK(frame.category == "um");
  REQUIRE(frame.rgb.size() == cv::Size(1242, 375));
  REQUIRE(frame.road.size() == frame.rgb.size());
  CHECK(cv::countNonZero(frame.road) == 61316);
  for (const char* name : {"alt", "adi", "depth", "intensity"}) {
    REQUIRE(frame.lidar.count(name) == 1);
    CHECK(frame.lidar.at(name).size() == frame.rgb.size());
    CHECK(frame.lidar.at(name).type() == CV_32F);
  }
  REQUIRE(frame.lidar_valid.size() == frame.rgb.size());
  CHECK(cv::countNonZero(frame.lidar_valid) > int(frame.rgb.total() / 2));

  // Copy the frame with a ground truth one pixel narrower than the image.
  const std::string root = fresh_dir("data_kitti_mismatch");
  for (const char* sub : {"image_2", "gt_image_2", "calib", "velodyne"})
    fs::create_directories(root + "/training/" + sub);
  fs::copy_file(kRoadImage, root + "/training/image_2/um_000000.png");
  fs::copy_file(kRoadCalib, root + "/training/calib/um_000000.txt");
  fs::copy_file(kRoadBin, root + "/training/velodyne/um_000000.bin");
  const cv::Mat gt = cv::imread(kRoadGt, cv::IMREAD_COLOR);
  const std::string gt_path = root + "/training/gt_image_2/um_road_000000.png";
  REQUIRE(cv::imwrite(gt_path, gt(cv::Rect(0, 0, gt.cols - 1, gt.rows))));
  REQUIRE_THROWS_WITH(load_frame(root, "training", "um_000000"),
                      Catch::Contains(gt_path) && Catch::Contains("1241x375") && Catch::Contains("1242x375"));
  // A testing frame without ground truth loads with empty road/valid.
  fs::remove(gt_path);
  const Frame no_gt = load_frame(root, "training", "um_000000");
  CHECK(no_gt.road.empty());
  CHECK(no_gt.valid.empty());
}
