// TensorBoard event files (eval/tensorboard.h): written, then read back record by record with
// the framing parsed and both CRCs checked here (tests/tfevents.h), every Event parsed with the
// classes generated from eval/proto/ (the official field numbers), and the values compared.
#include <catch2/catch.hpp>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <filesystem>
#include <fstream>
#include <unistd.h>

#include "eval/tensorboard.h"
#include "nn/build_info.h"
#include "nn/crc32c.h"

#if defined(ROADFUSE_WITH_TENSORBOARD)
#include "tfevents.h"
#endif

using namespace roadfuse;
namespace fs = std::filesystem;

namespace {

std::string temp_dir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("roadfuse_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  return p.string();
}

}  // namespace

TEST_CASE("tensorboard: a TFRecord frame is length, masked CRCs and data", "[eval][tensorboard]") {
  const std::string data = "123456789";
  const std::string frame = eval::tfrecord_frame(data);
  REQUIRE(frame.size() == 8 + 4 + data.size() + 4);
  // Length 9, little endian.
  CHECK(frame.substr(0, 8) == std::string("\x09\0\0\0\0\0\0\0", 8));
  const auto le32 = [&](std::size_t at) {
    uint32_t v = 0;
    for (int i = 3; i >= 0; --i) v = (v << 8) | static_cast<unsigned char>(frame[at + static_cast<std::size_t>(i)]);
    return v;
  };
  CHECK(le32(8) == nn::mask_crc32c(nn::crc32c(frame.data(), 8)));
  CHECK(frame.substr(12, data.size()) == data);
  CHECK(le32(12 + data.size()) == nn::mask_crc32c(0xE3069283u));  // CRC-32C("123456789")
}

#if defined(ROADFUSE_WITH_TENSORBOARD)

TEST_CASE("tensorboard: scalars and an image read back as written", "[eval][tensorboard]") {
  const std::string dir = temp_dir("tb_writer") + "/tb";
  std::string path;
  cv::Mat picture(30, 50, CV_8UC3, cv::Scalar(10, 200, 30));
  cv::rectangle(picture, cv::Rect(5, 5, 20, 10), cv::Scalar(255, 0, 0), cv::FILLED);
  const double before = static_cast<double>(std::time(nullptr));
  {
    eval::EventWriter writer(dir);
    path = writer.path();
    writer.scalar("train/loss", 1, 0.75);
    writer.scalar("train/loss", 2, 0.5);
    writer.scalar("train/lr", 2, 1e-3);
    writer.image("val/overlay", 2, picture);
  }
  const std::string name = fs::path(path).filename().string();
  CHECK(fs::path(path).parent_path() == fs::path(dir));
  CHECK(name.rfind("events.out.tfevents.", 0) == 0);
  CHECK(name.size() > nn::host_name().size());
  CHECK(name.compare(name.size() - nn::host_name().size(), std::string::npos, nn::host_name()) == 0);

  const std::vector<tensorboard::Event> events = test::read_events(path);
  REQUIRE(events.size() == 5);
  CHECK(events[0].file_version() == "brain.Event:2");
  CHECK_FALSE(events[0].has_summary());
  for (const auto& e : events) {
    CHECK(e.wall_time() >= before - 1);
    CHECK(e.wall_time() <= static_cast<double>(std::time(nullptr)) + 1);
  }
  const struct {
    const char* tag;
    int64_t step;
    float value;
  } scalars[] = {{"train/loss", 1, 0.75f}, {"train/loss", 2, 0.5f}, {"train/lr", 2, 1e-3f}};
  for (int i = 0; i < 3; ++i) {
    const tensorboard::Event& e = events[static_cast<std::size_t>(i + 1)];
    INFO("scalar " << i);
    CHECK(e.step() == scalars[i].step);
    REQUIRE(e.summary().value_size() == 1);
    CHECK(e.summary().value(0).tag() == scalars[i].tag);
    REQUIRE(e.summary().value(0).value_case() == tensorboard::Summary::Value::kSimpleValue);
    CHECK(e.summary().value(0).simple_value() == scalars[i].value);
  }
  const tensorboard::Event& e = events[4];
  CHECK(e.step() == 2);
  REQUIRE(e.summary().value_size() == 1);
  CHECK(e.summary().value(0).tag() == "val/overlay");
  REQUIRE(e.summary().value(0).has_image());
  const tensorboard::Summary::Image& image = e.summary().value(0).image();
  CHECK(image.height() == 30);
  CHECK(image.width() == 50);
  CHECK(image.colorspace() == 3);
  const std::string& png = image.encoded_image_string();
  REQUIRE(png.size() > 8);
  CHECK(png.substr(0, 8) == "\x89PNG\r\n\x1a\n");
  const cv::Mat decoded = cv::imdecode(std::vector<uchar>(png.begin(), png.end()), cv::IMREAD_UNCHANGED);
  REQUIRE(decoded.rows == 30);
  REQUIRE(decoded.cols == 50);
  CHECK(cv::norm(decoded, picture, cv::NORM_INF) == 0);  // PNG is lossless

  // A second writer in the same second does not reuse the name.
  {
    eval::EventWriter a(dir);
    eval::EventWriter b(dir);
    CHECK(a.path() != b.path());
  }
  fs::remove_all(fs::path(dir).parent_path());
}

TEST_CASE("tensorboard: a folder that cannot be made is an error naming it", "[eval][tensorboard]") {
  const std::string dir = temp_dir("tb_blocked");
  fs::create_directories(dir);
  { std::ofstream(dir + "/file") << "x"; }
  REQUIRE_THROWS_WITH(eval::EventWriter(dir + "/file/tb"), Catch::Contains(dir + "/file/tb"));
  fs::remove_all(dir);
}

#else

TEST_CASE("tensorboard: without protobuf the writer says why", "[eval][tensorboard]") {
  CHECK_FALSE(eval::tensorboard_available());
  REQUIRE_THROWS_WITH(eval::EventWriter("somewhere"), Catch::Contains("protobuf"));
  WARN("built without protoc/libprotobuf: the event files are not tested");
}

#endif
