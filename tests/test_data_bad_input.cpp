// Readers on bad input: each case is an error naming the file and the field (or a warning on
// stderr), never a crash or a silently wrong number. Inputs are written to a scratch folder.
#include <catch2/catch.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "data/cache.h"
#include "data/calib.h"
#include "data/kitti.h"
#include "data/lidar_export.h"
#include "data/lidar_images.h"
#include "data/pointcloud.h"
#include "nn/atomic_file.h"
#include "nn/safetensors.h"
#include "tests/test_helpers.h"

using namespace roadfuse::data;
using namespace roadfuse::test;
namespace fs = std::filesystem;

namespace {

std::string floats_bytes(const std::vector<float>& values) {
  return std::string(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(float));
}

// Three plausible points, then `bad` as field `slot` of point 1.
std::vector<float> cloud_with(int slot, float bad) {
  std::vector<float> xyzi = {10, 1, -1.5f, 0.5f, 12, -2, -1.6f, 0.25f, 20, 3, -1.7f, 0.0f};
  xyzi[4 + slot] = bad;
  return xyzi;
}

// Captures std::cerr while alive.
struct CerrCapture {
  std::ostringstream text;
  std::streambuf* old;
  CerrCapture() : old(std::cerr.rdbuf(text.rdbuf())) {}
  ~CerrCapture() { std::cerr.rdbuf(old); }
};

// A copy of the real um_000000 frame under ROOT/training.
std::string copy_real_frame(const std::string& name) {
  const std::string root = fresh_dir("data_bad_input_" + name);
  for (const char* sub : {"image_2", "gt_image_2", "calib", "velodyne"})
    fs::create_directories(root + "/training/" + sub);
  fs::copy_file(kRoadImage, root + "/training/image_2/um_000000.png");
  fs::copy_file(kRoadGt, root + "/training/gt_image_2/um_road_000000.png");
  fs::copy_file(kRoadCalib, root + "/training/calib/um_000000.txt");
  fs::copy_file(kRoadBin, root + "/training/velodyne/um_000000.bin");
  return root;
}

}  // namespace

TEST_CASE("data: a PCD whose POINTS do not fit the file is an error naming POINTS", "[data][pointcloud][pcd][errors]") {
  const std::string dir = fresh_dir("data_bad_input_pcd_points");
  const std::string header = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n";
  // Huge counts used to overflow the allocation (segfault) or end in a bare std::bad_alloc.
  for (const char* points : {"4611686018427387904", "1000000000000", "2"}) {
    for (const char* data : {"binary", "ascii"}) {
      const std::string path = dir + "/points_" + points + "_" + data + ".pcd";
      write_text(path, header + "POINTS " + points + "\nDATA " + data + "\n" +
                           (std::string(data) == "ascii" ? "1 2 3\n" : floats_bytes({1, 2, 3})));
      REQUIRE_THROWS_WITH(read_pcd(path), Catch::Contains(path) && Catch::Contains("POINTS") &&
                                              Catch::Contains(points));
    }
  }
  // WIDTH x HEIGHT alone: overflow-safe, and checked against the data the same way.
  const std::string overflow = dir + "/overflow.pcd";
  write_text(overflow, header + "WIDTH 4294967296\nHEIGHT 4294967297\nDATA binary\n");
  REQUIRE_THROWS_WITH(read_pcd(overflow), Catch::Contains(overflow) && Catch::Contains("overflows"));
  const std::string wide = dir + "/wide.pcd";
  write_text(wide, header + "WIDTH 1000000000\nHEIGHT 1000\nDATA binary\n" + floats_bytes({1, 2, 3}));
  REQUIRE_THROWS_WITH(read_pcd(wide), Catch::Contains(wide) && Catch::Contains("POINTS"));
  // POINTS disagreeing with WIDTH x HEIGHT.
  const std::string disagree = dir + "/disagree.pcd";
  write_text(disagree, header + "WIDTH 2\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3\n");
  REQUIRE_THROWS_WITH(read_pcd(disagree), Catch::Contains(disagree) && Catch::Contains("POINTS") &&
                                              Catch::Contains("WIDTH"));
  // An absurd field SIZE is a header error, not an overflowing record size.
  const std::string big_size = dir + "/big_size.pcd";
  write_text(big_size, "FIELDS x y z\nSIZE 4 4 4611686018427387904\nTYPE F F F\nPOINTS 1\nDATA binary\n");
  REQUIRE_THROWS_WITH(read_pcd(big_size), Catch::Contains(big_size) && Catch::Contains("SIZE"));
  // "DATA binary" as the last line without its newline (found by the PCD fuzzer): the data
  // would start past the end of the file; it holds no points, so POINTS 1 does not fit.
  const std::string no_newline = dir + "/no_newline.pcd";
  write_text(no_newline, "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 1\nDATA binary");
  REQUIRE_THROWS_WITH(read_pcd(no_newline), Catch::Contains(no_newline) && Catch::Contains("POINTS"));
  // The same header with a count that fits still reads.
  const std::string good = dir + "/good.pcd";
  write_text(good, header + "WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary\n" + floats_bytes({1, 2, 3}));
  CHECK(read_pcd(good).xyzi == std::vector<float>{1, 2, 3, 0});
}

TEST_CASE("data: non-finite and absurd points are errors naming the file and the point", "[data][pointcloud][errors]") {
  const std::string dir = fresh_dir("data_bad_input_nonfinite");
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  struct Case {
    int slot;
    float value;
    const char* says;
  };
  const Case cases[] = {{0, nan, "point 1: x is nan"},      {1, inf, "point 1: y is inf"},
                        {2, -inf, "point 1: z is -inf"},    {3, nan, "point 1: intensity is nan"},
                        {0, 1.5e37f, "point 1: x is 1.5e+37"}, {2, -2000.0f, "point 1: z is -2000"},
                        {3, 1e9f, "point 1: intensity is 1e+09"}};
  for (const Case& c : cases) {
    const std::vector<float> xyzi = cloud_with(c.slot, c.value);
    const std::string bin = dir + "/um_000000.bin";
    write_text(bin, floats_bytes(xyzi));
    REQUIRE_THROWS_WITH(read_velodyne_bin(bin), Catch::Contains(bin) && Catch::Contains(c.says));
    REQUIRE_THROWS_WITH(read_point_cloud(bin), Catch::Contains(bin) && Catch::Contains(c.says));

    const std::string pcd = dir + "/um_000000.pcd";
    write_text(pcd, "FIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nPOINTS 3\n"
                    "DATA binary\n" + floats_bytes(xyzi));
    REQUIRE_THROWS_WITH(read_pcd(pcd), Catch::Contains(pcd) && Catch::Contains(c.says));
  }
  // ASCII PCD: strtod reads "nan" and "inf"; a float64 too large for float32 becomes inf.
  const std::string ascii = dir + "/ascii.pcd";
  write_text(ascii, "FIELDS x y z\nSIZE 4 4 8\nTYPE F F F\nPOINTS 2\nDATA ascii\n1 2 3\n4 nan 6\n");
  REQUIRE_THROWS_WITH(read_pcd(ascii), Catch::Contains(ascii) && Catch::Contains("point 1: y is nan"));
  write_text(ascii, "FIELDS x y z\nSIZE 4 4 8\nTYPE F F F\nPOINTS 2\nDATA ascii\n1 2 1e300\n4 5 6\n");
  REQUIRE_THROWS_WITH(read_pcd(ascii), Catch::Contains(ascii) && Catch::Contains("point 0: z is inf"));
  // The bound is documented and the real scan is well inside it.
  CHECK(kMaxPointCoordinate == 1000.0f);
  CHECK(read_velodyne_bin(kRoadBin).size() == 121238);
}

TEST_CASE("data: calib with nan/inf values or a duplicated key is an error naming the key", "[data][calib][errors]") {
  const std::string dir = fresh_dir("data_bad_input_calib");
  const std::string text = roadfuse::nn::read_file(kRoadCalib);
  // The road calib with its P2 line replaced.
  auto with_p2 = [&](const std::string& p2) {
    std::istringstream in(text);
    std::string out, line;
    while (std::getline(in, line)) out += (line.rfind("P2:", 0) == 0 ? p2 : line) + "\n";
    return out;
  };
  const std::string p2 = "7.215377e+02 0 6.095593e+02 4.485728e+01 0 7.215377e+02 1.728540e+02 "
                         "2.163791e-01 0 0 1 2.745884e-03";
  for (const char* bad : {"nan", "inf", "-inf", "NaN", "1e999"}) {
    const std::string path = dir + "/bad.txt";
    write_text(path, with_p2("P2: " + std::string(bad) + p2.substr(p2.find(' '))));
    REQUIRE_THROWS_WITH(read_calib(path), Catch::Contains(path) && Catch::Contains("'P2'") &&
                                              Catch::Contains(bad));
  }
  const std::string twice = dir + "/twice.txt";
  write_text(twice, text + "P2: " + p2 + "\n");
  REQUIRE_THROWS_WITH(read_calib(twice), Catch::Contains(twice) && Catch::Contains("'P2'") &&
                                             Catch::Contains("twice"));
  // The original still reads.
  const std::string same = dir + "/same.txt";
  write_text(same, with_p2("P2: " + p2));
  CHECK(read_calib(same).P2(0, 0) == Approx(721.5377));
}

TEST_CASE("data: a frame without LiDAR coverage loads with a warning naming the frame", "[data][frame][lidar_images]") {
  const std::string root = copy_real_frame("no_lidar");
  const std::string bin = root + "/training/velodyne/um_000000.bin";
  {
    CerrCapture cerr;
    load_frame(root, "training", "um_000000");
    CHECK(cerr.text.str().empty());  // the real scan: no warning
  }
  write_text(bin, "");  // an empty scan
  {
    CerrCapture cerr;
    const Frame frame = load_frame(root, "training", "um_000000");
    CHECK(cv::countNonZero(frame.lidar_valid) == 0);
    const std::string said = cerr.text.str();
    CHECK_THAT(said, Catch::Contains("warning") && Catch::Contains("um_000000") &&
                         Catch::Contains(bin) && Catch::Contains("0 points"));
    CHECK_THAT(frame.lidar_warning, Catch::Contains(bin) && Catch::Contains("0 points"));
  }
  // Points, but all behind the camera (negative velodyne x).
  write_text(bin, floats_bytes({-10, 0, -1, 0, -12, 1, -1, 0, -15, -1, -1, 0}));
  {
    CerrCapture cerr;
    load_frame(root, "training", "um_000000");
    CHECK_THAT(cerr.text.str(), Catch::Contains("um_000000") &&
                                    Catch::Contains("0 of the 3 points") && Catch::Contains("all zero"));
  }
}

TEST_CASE("data: --strict makes a frame without LiDAR coverage an error, built or cached", "[data][frame][cache][errors]") {
  // Five copies of the real frame; umm_000001 has an empty scan.
  const std::string root = copy_real_frame("strict");
  const std::vector<std::string> ids = {"um_000001", "um_000002", "umm_000000", "umm_000001"};
  for (const std::string& id : ids) {
    const std::string cat = id.substr(0, id.find('_')), num = id.substr(id.find('_') + 1);
    fs::copy_file(kRoadImage, root + "/training/image_2/" + id + ".png");
    fs::copy_file(kRoadGt, root + "/training/gt_image_2/" + cat + "_road_" + num + ".png");
    fs::copy_file(kRoadCalib, root + "/training/calib/" + id + ".txt");
    fs::copy_file(kRoadBin, root + "/training/velodyne/" + id + ".bin");
  }
  const std::string bad_bin = root + "/training/velodyne/umm_000001.bin";
  write_text(bad_bin, "");
  DataOptions options;
  options.root = root;
  options.cache_dir = root + "/cache";
  options.inputs = {"rgb", "adi"};
  options.height = 12;
  options.width = 40;
  options.split.folds = 2;
  options.augment.copies = 1;
  options.augment.mirror = false;
  const std::string dir = cache_dir_for(options);
  CerrCapture cerr;  // the warnings of the non-strict loads

  options.strict = true;  // a fresh build stops at the frame, naming it and its scan
  CHECK_THROWS_WITH(prepare(options), Catch::Contains("umm_000001") && Catch::Contains(bad_bin) &&
                                          Catch::Contains("0 points") && Catch::Contains("--strict"));
  CHECK_FALSE(CacheView::is_complete(dir));

  options.strict = false;  // without --strict: built, with the warning
  CHECK(prepare(options).size() == 5);
  CHECK_THAT(cerr.text.str(), Catch::Contains("warning: frame umm_000001"));

  options.strict = true;  // the cache remembers the frame: reusing it with --strict is refused
  CHECK_THROWS_WITH(prepare(options), Catch::Contains(dir + "/index.json") &&
                                          Catch::Contains("umm_000001") && Catch::Contains("1 frame(s)"));

  options.inputs = {"rgb"};  // a camera-only model does not need the scan: --strict lets it pass
  CHECK(prepare(options).size() == 5);

  // lidar-images --strict writes nothing for the frame.
  const std::string out = root + "/lidar_images";
  CHECK_THROWS_WITH(export_lidar_images(root, "training", "umm_000001", out, {}, /*strict=*/true),
                    Catch::Contains("umm_000001") && Catch::Contains("--strict"));
  CHECK_FALSE(fs::exists(out));
  CHECK(export_lidar_images(root, "training", "umm_000001", out, {}, /*strict=*/false).files.size() > 0);
}

TEST_CASE("data: ground truth must be 3-channel with KITTI's class colours only", "[data][gt][errors]") {
  const std::string dir = fresh_dir("data_bad_input_gt");
  cv::Mat road, valid;
  // A grey GT used to read as white: the whole frame road.
  const std::string grey = dir + "/um_road_000000.png";
  REQUIRE(cv::imwrite(grey, cv::Mat(20, 30, CV_8U, cv::Scalar(255))));
  REQUIRE_THROWS_WITH(read_road_gt(grey, road, valid),
                      Catch::Contains(grey) && Catch::Contains("3-channel") && Catch::Contains("1 channel"));
  const std::string rgba = dir + "/rgba.png";
  REQUIRE(cv::imwrite(rgba, cv::Mat(20, 30, CV_8UC4, cv::Scalar(255, 0, 255, 255))));
  REQUIRE_THROWS_WITH(read_road_gt(rgba, road, valid), Catch::Contains(rgba) && Catch::Contains("4 channel"));
  const std::string deep = dir + "/deep.png";
  REQUIRE(cv::imwrite(deep, cv::Mat(20, 30, CV_16UC3, cv::Scalar(65535, 0, 65535))));
  REQUIRE_THROWS_WITH(read_road_gt(deep, road, valid), Catch::Contains(deep) && Catch::Contains("16-bit"));

  // Another format behind a .png name (here a JPEG and an empty file) is refused by its first bytes,
  // before any decoder guesses at it.
  const std::string jpeg = dir + "/jpeg_named.png";
  {
    std::vector<uchar> bytes;
    REQUIRE(cv::imencode(".jpg", cv::Mat(20, 30, CV_8UC3, cv::Scalar(255, 0, 255)), bytes));
    std::ofstream(jpeg, std::ios::binary).write(reinterpret_cast<const char*>(bytes.data()),
                                                static_cast<std::streamsize>(bytes.size()));
  }
  REQUIRE_THROWS_WITH(read_road_gt(jpeg, road, valid), Catch::Contains(jpeg) && Catch::Contains("not a PNG") &&
                                                           Catch::Contains("ff d8"));
  const std::string empty = dir + "/empty.png";
  std::ofstream(empty, std::ios::binary).close();
  REQUIRE_THROWS_WITH(read_road_gt(empty, road, valid), Catch::Contains(empty) && Catch::Contains("empty"));

  // Road painted green (BGR 0,255,0) used to become don't care.
  cv::Mat gt(20, 30, CV_8UC3, cv::Scalar(0, 0, 255));
  gt(cv::Rect(0, 10, 30, 10)).setTo(cv::Scalar(255, 0, 255));
  const std::string good = dir + "/good.png";
  REQUIRE(cv::imwrite(good, gt));
  read_road_gt(good, road, valid);
  CHECK(cv::countNonZero(road) == 300);
  CHECK(cv::countNonZero(valid) == 600);
  gt.at<cv::Vec3b>(12, 7) = cv::Vec3b(0, 255, 0);
  const std::string green = dir + "/green.png";
  REQUIRE(cv::imwrite(green, gt));
  REQUIRE_THROWS_WITH(read_road_gt(green, road, valid),
                      Catch::Contains(green) && Catch::Contains("(x 7, y 12)") &&
                          Catch::Contains("RGB (0, 255, 0)"));
  // Near-magenta (anti-aliased) and pure blue are not classes either.
  gt.at<cv::Vec3b>(12, 7) = cv::Vec3b(250, 0, 255);
  REQUIRE(cv::imwrite(green, gt));
  REQUIRE_THROWS_WITH(read_road_gt(green, road, valid), Catch::Contains("RGB (255, 0, 250)"));
  gt.at<cv::Vec3b>(12, 7) = cv::Vec3b(255, 0, 0);
  REQUIRE(cv::imwrite(green, gt));
  REQUIRE_THROWS_WITH(read_road_gt(green, road, valid), Catch::Contains("RGB (0, 0, 255)"));

  // The real KITTI GT still decodes exactly as before (counts of test_data_kitti.cpp).
  read_road_gt(kRoadGt, road, valid);
  CHECK(cv::countNonZero(road) == 61316);
  CHECK(cv::countNonZero(valid) == 61316 + 398964);
}

TEST_CASE("data: a frame with gt, calib or velodyne but no image is an error naming the image", "[data][layout][errors]") {
  const std::string root = copy_real_frame("incomplete");
  CHECK(list_frames(root, "training") == std::vector<std::string>{"um_000000"});
  const std::string image = root + "/training/image_2/um_000001.png";
  for (const char* file : {"gt_image_2/um_road_000001.png", "calib/um_000001.txt",
                           "velodyne/um_000001.bin", "velodyne/um_000001.pcd"}) {
    const std::string path = root + "/training/" + file;
    write_text(path, "x");
    REQUIRE_THROWS_WITH(list_frames(root, "training"),
                        Catch::Contains(image) && Catch::Contains("not found") && Catch::Contains(path));
    fs::remove(path);
  }
  // Lane GT and names that are no road ids do not make frames.
  write_text(root + "/training/gt_image_2/um_lane_000001.png", "x");
  write_text(root + "/training/calib/notes.txt", "x");
  CHECK(list_frames(root, "training") == std::vector<std::string>{"um_000000"});
}

TEST_CASE("data: a model reading the intensity refuses a scan without one or outside [0, 1], warns on all zero",
          "[data][frame][lidar_images][errors]") {
  const std::string root = copy_real_frame("intensity");
  const std::string bin = root + "/training/velodyne/um_000000.bin";
  LoadOptions reads_intensity;
  reads_intensity.maps = LidarMaps::for_inputs({"rgb", "intensity"});
  LoadOptions reads_adi;
  reads_adi.maps = LidarMaps::for_inputs({"rgb", "adi"});
  DataOptions options;
  options.root = root;
  options.inputs = {"rgb", "intensity"};

  SECTION("a PCD without an intensity field") {
    fs::remove(bin);
    const std::string pcd = root + "/training/velodyne/um_000000.pcd";
    fs::copy_file(kKitti + "/extras/um_000000.pcd", pcd);
    REQUIRE_THROWS_WITH(load_frame(root, "training", "um_000000", {}, reads_intensity),
                        Catch::Contains(pcd) && Catch::Contains("no intensity field"));
    // The cache's loader applies the same rule for such a model ...
    REQUIRE_THROWS_WITH(kitti_frame_source(options).load("um_000000"), Catch::Contains(pcd));
    // ... and a model that does not read the intensity takes the scan.
    CHECK_NOTHROW(load_frame(root, "training", "um_000000", {}, reads_adi));
    options.inputs = {"rgb", "adi"};
    CHECK_NOTHROW(kitti_frame_source(options).load("um_000000"));
  }
  SECTION("intensities outside [0, 1]: 8-bit reflectance, or negative") {
    // (The intensities of the test copy of um_000000 are all 0: these are made up, point 0 at 0.)
    PointCloud cloud = read_velodyne_bin(kRoadBin);
    const float scale = GENERATE(255.0f, -1.0f);
    for (std::size_t p = 0; p < cloud.size(); ++p) cloud.xyzi[4 * p + 3] = static_cast<float>(p % 100) / 100.0f * scale;
    write_velodyne_bin(bin, cloud);
    REQUIRE_THROWS_WITH(load_frame(root, "training", "um_000000", {}, reads_intensity),
                        Catch::Contains(bin) && Catch::Contains("point 1: intensity") &&
                            Catch::Contains("outside [0, 1]"));
    REQUIRE_THROWS_WITH(kitti_frame_source(options).load("um_000000"), Catch::Contains(bin));
    CHECK_NOTHROW(load_frame(root, "training", "um_000000", {}, reads_adi));
  }
  SECTION("all intensities zero: a warning naming the file") {
    PointCloud cloud = read_velodyne_bin(kRoadBin);
    for (std::size_t p = 0; p < cloud.size(); ++p) cloud.xyzi[4 * p + 3] = 0.0f;
    write_velodyne_bin(bin, cloud);
    CerrCapture cerr;
    CHECK_NOTHROW(load_frame(root, "training", "um_000000", {}, reads_intensity));
    CHECK_THAT(cerr.text.str(), Catch::Contains("warning") && Catch::Contains(bin) &&
                                    Catch::Contains("every intensity"));
  }
  SECTION("intensities in [0, 1] pass without a warning") {
    PointCloud cloud = read_velodyne_bin(kRoadBin);
    for (std::size_t p = 0; p < cloud.size(); ++p) cloud.xyzi[4 * p + 3] = static_cast<float>(p % 101) / 100.0f;
    write_velodyne_bin(bin, cloud);
    CerrCapture cerr;
    CHECK_NOTHROW(load_frame(root, "training", "um_000000", {}, reads_intensity));
    CHECK(cerr.text.str().find("intensity") == std::string::npos);
  }
  fs::remove_all(root);
}

TEST_CASE("data: a calib with a UTF-8 byte order mark reads as without it", "[data][calib]") {
  const std::string dir = fresh_dir("data_bad_input_calib_bom");
  const std::string path = dir + "/bom.txt";
  write_text(path, "\xEF\xBB\xBF" + roadfuse::nn::read_file(kRoadCalib));
  const Calib with = read_calib(path), without = read_calib(kRoadCalib);
  CHECK(with.P0 == without.P0);
  CHECK(with.velo_to_image() == without.velo_to_image());
  fs::remove_all(dir);
}

TEST_CASE("data: an all-zero P2 or R0_rect is an error naming the calib file and the key", "[data][calib][errors]") {
  const std::string root = copy_real_frame("calib_zero");
  const std::string calib = root + "/training/calib/um_000000.txt";
  const std::string text = roadfuse::nn::read_file(kRoadCalib);
  const auto [key, count] = GENERATE(std::make_pair(std::string("P2"), 12), std::make_pair(std::string("R0_rect"), 9));
  std::istringstream in(text);
  std::string edited, line;
  while (std::getline(in, line)) {
    if (line.rfind(key + ":", 0) == 0) {
      line = key + ":";
      for (int i = 0; i < count; ++i) line += " 0.000000000000e+00";
    }
    edited += line + "\n";
  }
  write_text(calib, edited);
  const std::string quoted = "'" + key + "'";
  REQUIRE_THROWS_WITH(read_calib(calib), Catch::Contains(calib) && Catch::Contains(quoted) && Catch::Contains("are 0"));
  // Loading the frame names the calib, not the scan.
  REQUIRE_THROWS_WITH(load_frame(root, "training", "um_000000"),
                      Catch::Contains(calib) && Catch::Contains(quoted) && Catch::Contains("are 0"));
  fs::remove_all(root);
}

TEST_CASE("data: a greyscale image_2 PNG is refused as colour, naming the file", "[data][image][errors]") {
  const std::string root = copy_real_frame("grey_image");
  const std::string image = root + "/training/image_2/um_000000.png";
  const cv::Mat colour = cv::imread(kRoadImage, cv::IMREAD_COLOR);
  cv::Mat grey;
  cv::cvtColor(colour, grey, cv::COLOR_BGR2GRAY);
  REQUIRE(cv::imwrite(image, grey));
  REQUIRE_THROWS_WITH(read_image(image), Catch::Contains(image) && Catch::Contains("greyscale"));
  REQUIRE_THROWS_WITH(load_frame(root, "training", "um_000000"), Catch::Contains(image));
  // Colour with alpha, and 16-bit colour, still read as 8-bit BGR (as before).
  cv::Mat bgra;
  cv::cvtColor(colour, bgra, cv::COLOR_BGR2BGRA);
  REQUIRE(cv::imwrite(image, bgra));
  CHECK(cv::norm(read_image(image), colour, cv::NORM_INF) == 0);
  cv::Mat wide;
  colour.convertTo(wide, CV_16U, 256.0);
  REQUIRE(cv::imwrite(image, wide));
  CHECK(cv::norm(read_image(image), colour, cv::NORM_INF) == 0);
  fs::remove_all(root);
}

TEST_CASE("data: a directory where a file belongs says so, for every reader", "[data][layout][errors]") {
  const std::string root = copy_real_frame("directories");
  const std::string training = root + "/training";
  const auto [file, sub] = GENERATE(std::make_pair(std::string("calib/um_000000.txt"), 0),
                                    std::make_pair(std::string("velodyne/um_000000.bin"), 1),
                                    std::make_pair(std::string("image_2/um_000000.png"), 2),
                                    std::make_pair(std::string("gt_image_2/um_road_000000.png"), 3));
  const std::string path = training + "/" + file;
  fs::remove(path);
  fs::create_directories(path);
  INFO(path);
#define IS_A_DIRECTORY (Catch::Contains(path) && Catch::Contains("is a directory"))
  if (sub == 0) CHECK_THROWS_WITH(read_calib(path), IS_A_DIRECTORY);
  if (sub == 1) CHECK_THROWS_WITH(read_point_cloud(path), IS_A_DIRECTORY);
  if (sub == 2) CHECK_THROWS_WITH(read_image(path), IS_A_DIRECTORY);
  if (sub == 3) {
    cv::Mat road, valid;
    CHECK_THROWS_WITH(read_road_gt(path, road, valid), IS_A_DIRECTORY);
  }
  CHECK_THROWS_WITH(load_frame(root, "training", "um_000000"), IS_A_DIRECTORY);
  CHECK_THROWS_WITH(roadfuse::nn::read_file(path), IS_A_DIRECTORY);
#undef IS_A_DIRECTORY
  // A checkpoint folder named like the file (the same reader).
  const std::string checkpoint = root + "/best.safetensors";
  fs::create_directories(checkpoint);
  CHECK_THROWS_WITH(roadfuse::nn::load_safetensors(checkpoint),
                    Catch::Contains(checkpoint) && Catch::Contains("is a directory"));
  fs::remove_all(root);
}

TEST_CASE("data: an image or map beyond 2^26 pixels is refused before allocating, naming it and the memory",
          "[data][image][errors]") {
  const std::string root = copy_real_frame("huge_image");
  const std::string image = root + "/training/image_2/um_000000.png";
  // A PNG whose header says 20000 x 20000 (the pixels are never reached).
  std::string png = roadfuse::nn::read_file(kRoadImage);
  for (int at : {16, 20})
    for (int b = 0; b < 4; ++b) png[at + b] = static_cast<char>((20000u >> (24 - 8 * b)) & 0xFFu);
  write_text(image, png);
  REQUIRE_THROWS_WITH(read_image(image), Catch::Contains(image) && Catch::Contains("20000 x 20000") &&
                                             Catch::Contains("GB") && Catch::Contains("8192 x 8192"));
  REQUIRE_THROWS_WITH(load_frame(root, "training", "um_000000"), Catch::Contains(image));
  // A grid of 100000 x 100000 for the maps (lidar-images --grid, data.lidar.resolution "network").
  LidarImageOptions grid;
  grid.resolution = "network";
  grid.grid_width = grid.grid_height = 100000;
  REQUIRE_THROWS_WITH(make_lidar_images(read_velodyne_bin(kRoadBin), read_calib(kRoadCalib), 1242, 375, grid),
                      Catch::Contains("--grid") && Catch::Contains("100000 x 100000") && Catch::Contains("GB"));
  CHECK_NOTHROW(check_image_size(8192, 8192, "x", 1));
  CHECK_THROWS(check_image_size(8192, 8193, "x", 1));
  fs::remove_all(root);
}
