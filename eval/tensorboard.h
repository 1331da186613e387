#pragma once
// TensorBoard event files: what `tensorboard --logdir RUN` reads to show a training run live.
//
// A file is a sequence of TFRecords, each
//   uint64 length (little endian) | uint32 masked CRC-32C of those 8 bytes |
//   length bytes of data          | uint32 masked CRC-32C of the data
// (nn/crc32c.h: mask_crc32c), whose data is a serialized tensorboard.Event (eval/proto/event.proto,
// a subset of TensorBoard's own definitions with the same field numbers). The first record is the
// event with file_version "brain.Event:2"; then one event per value: a scalar
// (Summary.Value.simple_value) or an image (Summary.Value.image: PNG bytes). Every record is
// flushed when written, so a live TensorBoard sees it at once, and a killed process leaves whole
// records before at most one torn one, which TensorBoard skips.
//
// Needs a build with protoc and libprotobuf (CMake's ROADFUSE_TENSORBOARD; Debian's
// protobuf-compiler, libprotobuf-dev). Without them tensorboard_available() is false and the
// writer's constructor throws with tensorboard_unavailable_reason().
#include <opencv2/core.hpp>

#include <cstdint>
#include <cstdio>
#include <string>

namespace roadfuse::eval {

bool tensorboard_available();
std::string tensorboard_unavailable_reason();  // "" when available

class EventWriter {
 public:
  // Creates `dir` (and its parents) and a new file dir/events.out.tfevents.<unix seconds>.<host>
  // (".<n>" appended when that name is taken), then writes the file_version record. Throws
  // naming the file when it cannot.
  explicit EventWriter(const std::string& dir);
  ~EventWriter();
  EventWriter(const EventWriter&) = delete;
  EventWriter& operator=(const EventWriter&) = delete;

  const std::string& path() const { return path_; }
  // One scalar (stored as a float, as TensorBoard's simple_value) at `step`.
  void scalar(const std::string& tag, int64_t step, double value);
  // One image at `step`: CV_8UC3 BGR or CV_8U grey, stored as PNG (OpenCV's imencode).
  void image(const std::string& tag, int64_t step, const cv::Mat& image);

 private:
  void write_event(const std::string& serialized);
  std::string path_;
  std::FILE* file_ = nullptr;
};

// The TFRecord framing of one record's data (length, masked CRCs): the bytes the writer appends.
std::string tfrecord_frame(const std::string& data);

}  // namespace roadfuse::eval
