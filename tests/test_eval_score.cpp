// `roadfuse score` end to end on a tiny KITTI-layout folder written here.
#include <catch2/catch.hpp>

#include <opencv2/imgcodecs.hpp>

#include <cstdlib>
#include <filesystem>

#include "eval/score.h"
#include "nn/atomic_file.h"
#include "nn/threads.h"
#include "tests/test_helpers.h"

using namespace roadfuse;
using namespace roadfuse::eval;
namespace fs = std::filesystem;

namespace {

constexpr int kWidth = 1242, kHeight = 375;

// KITTI GT colours (BGR): road (255,0,255), valid non-road (0,0,255), invalid black.
cv::Mat gt_image(const cv::Mat& road, const cv::Mat& valid) {
  cv::Mat gt(road.size(), CV_8UC3, cv::Scalar(0, 0, 0));
  gt.setTo(cv::Scalar(0, 0, 255), valid);
  gt.setTo(cv::Scalar(255, 0, 255), road & valid);
  return gt;
}

struct TinyKitti {
  std::string root, pred;
  cv::Mat road_um, valid_um, road_uu, valid_uu;
};

TinyKitti make_tiny_kitti(const std::string& name) {
  TinyKitti t;
  const fs::path base = roadfuse::test::fresh_path("eval_" + name);
  t.root = (base / "kitti").string();
  t.pred = (base / "pred").string();
  fs::create_directories(t.root + "/training/gt_image_2");
  fs::create_directories(t.root + "/training/calib");
  fs::create_directories(t.root + "/training/image_2");
  fs::create_directories(t.pred);
  // um: road in the bottom 120 rows; the top 100 rows invalid.
  t.road_um = cv::Mat::zeros(kHeight, kWidth, CV_8U);
  t.road_um.rowRange(kHeight - 120, kHeight).setTo(1);
  t.valid_um = cv::Mat::ones(kHeight, kWidth, CV_8U);
  t.valid_um.rowRange(0, 100).setTo(0);
  // uu: road in a central band of columns.
  t.road_uu = cv::Mat::zeros(kHeight, kWidth, CV_8U);
  t.road_uu(cv::Rect(400, 200, 400, 175)).setTo(1);
  t.valid_uu = cv::Mat::ones(kHeight, kWidth, CV_8U);
  cv::imwrite(t.root + "/training/gt_image_2/um_road_000000.png", gt_image(t.road_um, t.valid_um));
  cv::imwrite(t.root + "/training/gt_image_2/uu_road_000003.png", gt_image(t.road_uu, t.valid_uu));
  // Lane GT is not road GT and must be ignored.
  cv::imwrite(t.root + "/training/gt_image_2/um_lane_000000.png", gt_image(t.road_um, t.valid_um));
  const std::string calib = nn::read_file(std::string(ROADFUSE_TEST_DATA) + "/eval/um_000000.txt");
  nn::write_file_atomic(t.root + "/training/calib/um_000000.txt", calib);
  nn::write_file_atomic(t.root + "/training/calib/uu_000003.txt", calib);
  // Predictions: um perfect, uu a constant 128.
  cv::imwrite(t.pred + "/um_road_000000.png", t.road_um * 255);
  cv::imwrite(t.pred + "/uu_road_000003.png", cv::Mat(kHeight, kWidth, CV_8U, cv::Scalar(128)));
  return t;
}

void remove_tiny(const TinyKitti& t) { fs::remove_all(fs::path(t.root).parent_path()); }

}  // namespace

TEST_CASE("eval: score pools a prediction folder per category like the devkit", "[eval][score]") {
  const TinyKitti t = make_tiny_kitti("score");
  const ScoreResult r = score_directory({t.pred, t.root, false});
  CHECK(r.frame_ids == std::vector<std::string>{"um_000000", "uu_000003"});
  CHECK(r.bev.empty());
  CHECK(r.perspective.categories() == std::vector<std::string>{"um", "uu", "all"});

  const RoadMetrics um = r.perspective.metrics("um");
  CHECK(um.maxf == Approx(0.99999999995).epsilon(0).margin(1e-14));
  CHECK(um.positives == 120 * kWidth);
  CHECK(um.negatives == (kHeight - 100 - 120) * kWidth);  // invalid rows count nowhere

  const RoadMetrics uu = r.perspective.metrics("uu");
  const double positives = 400.0 * 175, all = double(kHeight) * kWidth;
  const double p = positives / (all + 1e-10);
  CHECK(uu.maxf == 2.0 * p / (p + 1.0 + 1e-10));  // everything predicted at k <= 128
  CHECK(uu.threshold_byte == 0);

  // "all" pools pixels of both frames: the same as one evaluator fed both frames.
  RoadEvaluator direct;
  direct.add(t.road_um * 255, t.road_um, t.valid_um, "um");
  direct.add(cv::Mat(kHeight, kWidth, CV_8U, cv::Scalar(128)), t.road_uu, t.valid_uu, "uu");
  CHECK(r.perspective.metrics("all").maxf == direct.metrics("all").maxf);
  CHECK(r.perspective.metrics("all").ap == direct.metrics("all").ap);
  CHECK(r.perspective.metrics("all").tp == direct.metrics("all").tp);

  // Same pools whatever the thread count.
  const int threads = nn::num_threads();
  nn::set_num_threads(1);
  const ScoreResult single = score_directory({t.pred, t.root, false});
  nn::set_num_threads(threads);
  for (const auto& name : {"um", "uu", "all"}) {
    CHECK(single.perspective.histogram(name).road == r.perspective.histogram(name).road);
    CHECK(single.perspective.histogram(name).non_road == r.perspective.histogram(name).non_road);
  }

  const auto j = score_json(r);
  CHECK(j["frames"].size() == 2);
  CHECK(j["perspective"]["all"]["maxf"].get<double>() == direct.metrics("all").maxf);
  CHECK_FALSE(j.contains("bev"));
  const std::string table = metrics_table(r.perspective);
  CHECK(table.find("MaxF") != std::string::npos);
  CHECK(table.find("um ") != std::string::npos);
  CHECK(table.find("100.00") != std::string::npos);
  remove_tiny(t);
}

TEST_CASE("eval: score in bird's-eye view", "[eval][score][bev]") {
  const TinyKitti t = make_tiny_kitti("score_bev");
  const ScoreResult r = score_directory({t.pred, t.root, true});
  REQUIRE_FALSE(r.bev.empty());
  const RoadMetrics um = r.bev.metrics("um");
  CHECK(um.maxf == Approx(0.99999999995).margin(1e-12));
  CHECK(um.positives > 0);
  CHECK(um.positives + um.negatives < 800 * 400);  // unmapped and invalid cells count nowhere
  CHECK(score_json(r).contains("bev"));

  fs::remove(t.root + "/training/calib/uu_000003.txt");
  CHECK_THROWS_WITH(score_directory({t.pred, t.root, true}), Catch::Contains("uu_000003.txt"));
  remove_tiny(t);
}

TEST_CASE("eval: score names the file on bad input", "[eval][score]") {
  const TinyKitti t = make_tiny_kitti("score_bad");
  cv::imwrite(t.pred + "/uu_road_000003.png", cv::Mat(50, 100, CV_8U, cv::Scalar(3)));
  CHECK_THROWS_WITH(score_directory({t.pred, t.root, false}),
                    Catch::Contains("uu_road_000003.png") && Catch::Contains("100x50") &&
                        Catch::Contains("1242x375"));
  fs::remove(t.pred + "/uu_road_000003.png");
  CHECK_THROWS_WITH(score_directory({t.pred, t.root, false}),
                    Catch::Contains("uu_road_000003.png") && Catch::Contains("missing"));
  nn::write_file_atomic(t.pred + "/uu_road_000003.png", "not a png");
  CHECK_THROWS_WITH(score_directory({t.pred, t.root, false}),
                    Catch::Contains("uu_road_000003.png") && Catch::Contains("cannot read"));
  CHECK_THROWS_WITH(score_directory({t.pred + "/nope", t.root, false}), Catch::Contains("nope"));
  CHECK_THROWS(score_directory({t.pred, t.root + "/nope", false}));
  remove_tiny(t);
}

TEST_CASE("eval: roadfuse score on the command line", "[eval][score][cli]") {
  const TinyKitti t = make_tiny_kitti("score_cli");
  const std::string out = t.pred + "/../scores.json", log = t.pred + "/../log.txt";
  const std::string cmd = std::string(ROADFUSE_BINARY) + " --threads 2 score --pred " + t.pred +
                          " --kitti " + t.root + " --bev --out " + out + " > " + log + " 2>&1";
  REQUIRE(std::system(cmd.c_str()) == 0);
  const std::string printed = nn::read_file(log);
  CHECK(printed.find("perspective view") != std::string::npos);
  CHECK(printed.find("bird's-eye view") != std::string::npos);
  const auto j = nlohmann::json::parse(nn::read_file(out));
  CHECK(j["perspective"]["um"]["maxf"].get<double>() == Approx(0.99999999995).margin(1e-14));
  CHECK(j["bev"].contains("all"));

  fs::remove(t.pred + "/um_road_000000.png");
  CHECK(std::system(cmd.c_str()) != 0);
  const std::string error = nn::read_file(log);
  CHECK(error.find("roadfuse: error:") != std::string::npos);
  CHECK(error.find("um_road_000000.png") != std::string::npos);
  remove_tiny(t);
}

TEST_CASE("eval: score accepts 8- and 16-bit grey predictions only", "[eval][score][errors]") {
  const TinyKitti t = make_tiny_kitti("score_types");
  const std::string uu = t.pred + "/uu_road_000003.png";
  const RoadHistogram reference = score_directory({t.pred, t.root, false}).perspective.histogram("uu");

  // A ramp of bytes, and the same probabilities as 16-bit (value * 257): identical histograms.
  cv::Mat ramp(kHeight, kWidth, CV_8U);
  for (int y = 0; y < kHeight; ++y)
    for (int x = 0; x < kWidth; ++x) ramp.at<uint8_t>(y, x) = static_cast<uint8_t>((x + y) % 256);
  REQUIRE(cv::imwrite(uu, ramp));
  const RoadHistogram bytes = score_directory({t.pred, t.root, false}).perspective.histogram("uu");
  cv::Mat wide;
  ramp.convertTo(wide, CV_16U, 257.0);
  wide.at<uint16_t>(0, 1) += 256;  // 257 + 256 = 513 < 2 * 257: still byte 1
  REQUIRE(cv::imwrite(uu, wide));
  const RoadHistogram words = score_directory({t.pred, t.root, false}).perspective.histogram("uu");
  CHECK(words.road == bytes.road);
  CHECK(words.non_road == bytes.non_road);
  CHECK(bytes.road != reference.road);

  // 0..255 written as 16-bit used to read as all zero.
  cv::Mat small;
  ramp.convertTo(small, CV_16U);
  REQUIRE(cv::imwrite(uu, small));
  CHECK_THROWS_WITH(score_directory({t.pred, t.root, false}),
                    Catch::Contains(uu) && Catch::Contains("16-bit") && Catch::Contains("65535"));
  // An all-zero 16-bit prediction is a valid "no road anywhere".
  REQUIRE(cv::imwrite(uu, cv::Mat::zeros(kHeight, kWidth, CV_16U)));
  CHECK(score_directory({t.pred, t.root, false}).perspective.histogram("uu").road[0] ==
        400 * 175);

  // Colour used to be converted to grey silently; grey+alpha and float are not probabilities either.
  REQUIRE(cv::imwrite(uu, cv::Mat(kHeight, kWidth, CV_8UC3, cv::Scalar(128, 128, 128))));
  CHECK_THROWS_WITH(score_directory({t.pred, t.root, false}),
                    Catch::Contains(uu) && Catch::Contains("8-bit with 3 channel(s)"));
  REQUIRE(cv::imwrite(uu, cv::Mat(kHeight, kWidth, CV_8UC4, cv::Scalar(128, 128, 128, 255))));
  CHECK_THROWS_WITH(score_directory({t.pred, t.root, false}),
                    Catch::Contains(uu) && Catch::Contains("4 channel(s)"));
  REQUIRE(cv::imwrite(uu, cv::Mat(kHeight, kWidth, CV_16UC3, cv::Scalar(1000, 1000, 1000))));
  CHECK_THROWS_WITH(score_directory({t.pred, t.root, false}),
                    Catch::Contains(uu) && Catch::Contains("16-bit with 3 channel(s)"));

  // `roadfuse score --help` says what it accepts.
  const std::string help = t.pred + "/../help.txt";
  REQUIRE(std::system((std::string(ROADFUSE_BINARY) + " score --help > " + help + " 2>&1").c_str()) == 0);
  const std::string text = nn::read_file(help);
  CHECK(text.find("16-bit (probability = value/65535") != std::string::npos);
  CHECK(text.find("8-bit (probability = value/255") != std::string::npos);
  remove_tiny(t);
}
