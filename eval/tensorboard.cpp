#include "eval/tensorboard.h"

#include <opencv2/imgcodecs.hpp>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <vector>

#include "nn/build_info.h"
#include "nn/crc32c.h"

#if defined(ROADFUSE_WITH_TENSORBOARD)
#include "eval/proto/event.pb.h"
#endif

namespace roadfuse::eval {

namespace fs = std::filesystem;

namespace {

void put_le(std::string& out, uint64_t value, int bytes) {
  for (int i = 0; i < bytes; ++i) out.push_back(static_cast<char>((value >> (8 * i)) & 0xffu));
}

double wall_time_now() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

}  // namespace

std::string tfrecord_frame(const std::string& data) {
  std::string out;
  out.reserve(data.size() + 16);
  put_le(out, data.size(), 8);
  put_le(out, nn::mask_crc32c(nn::crc32c(out.data(), 8)), 4);
  out += data;
  put_le(out, nn::mask_crc32c(nn::crc32c(data)), 4);
  return out;
}

#if defined(ROADFUSE_WITH_TENSORBOARD)

bool tensorboard_available() { return true; }
std::string tensorboard_unavailable_reason() { return ""; }

EventWriter::EventWriter(const std::string& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir))
    throw std::runtime_error(dir + ": cannot create the TensorBoard folder: " + ec.message());
  const long long seconds = static_cast<long long>(wall_time_now());
  const std::string stem = dir + "/events.out.tfevents." + std::to_string(seconds) + "." + nn::host_name();
  path_ = stem;
  for (int n = 1; fs::exists(path_); ++n) path_ = stem + "." + std::to_string(n);
  file_ = std::fopen(path_.c_str(), "wb");
  if (!file_) throw std::runtime_error(path_ + ": cannot create: " + std::strerror(errno));
  tensorboard::Event event;
  event.set_wall_time(wall_time_now());
  event.set_step(0);
  event.set_file_version("brain.Event:2");
  write_event(event.SerializeAsString());
}

EventWriter::~EventWriter() {
  if (file_) std::fclose(file_);
}

void EventWriter::write_event(const std::string& serialized) {
  const std::string record = tfrecord_frame(serialized);
  if (std::fwrite(record.data(), 1, record.size(), file_) != record.size() || std::fflush(file_) != 0)
    throw std::runtime_error(path_ + ": write failed: " + std::strerror(errno));
}

void EventWriter::scalar(const std::string& tag, int64_t step, double value) {
  tensorboard::Event event;
  event.set_wall_time(wall_time_now());
  event.set_step(step);
  tensorboard::Summary::Value* v = event.mutable_summary()->add_value();
  v->set_tag(tag);
  v->set_simple_value(static_cast<float>(value));
  write_event(event.SerializeAsString());
}

void EventWriter::image(const std::string& tag, int64_t step, const cv::Mat& image) {
  if (image.empty() || (image.type() != CV_8UC3 && image.type() != CV_8UC1))
    throw std::invalid_argument(path_ + ": image '" + tag + "': expected CV_8UC3 BGR or CV_8U grey");
  std::vector<uchar> png;
  if (!cv::imencode(".png", image, png))
    throw std::runtime_error(path_ + ": image '" + tag + "': PNG encoding failed");
  tensorboard::Event event;
  event.set_wall_time(wall_time_now());
  event.set_step(step);
  tensorboard::Summary::Value* v = event.mutable_summary()->add_value();
  v->set_tag(tag);
  tensorboard::Summary::Image* im = v->mutable_image();
  im->set_height(image.rows);
  im->set_width(image.cols);
  im->set_colorspace(image.channels() == 3 ? 3 : 1);
  im->set_encoded_image_string(std::string(png.begin(), png.end()));
  write_event(event.SerializeAsString());
}

#else

bool tensorboard_available() { return false; }
std::string tensorboard_unavailable_reason() {
  return "this roadfuse was built without protoc/libprotobuf, so it writes no TensorBoard event "
         "files (install protobuf-compiler and libprotobuf-dev, scripts/setup.sh, and rebuild)";
}

EventWriter::EventWriter(const std::string& dir) {
  throw std::runtime_error(dir + ": " + tensorboard_unavailable_reason());
}
EventWriter::~EventWriter() = default;
void EventWriter::write_event(const std::string&) {}
void EventWriter::scalar(const std::string&, int64_t, double) {}
void EventWriter::image(const std::string&, int64_t, const cv::Mat&) {}

#endif

}  // namespace roadfuse::eval
