#pragma once
// Reads a TensorBoard event file back for the tests: the TFRecord framing is parsed here, on its
// own (uint64 length, masked CRC-32C of the length, data, masked CRC-32C of the data; both CRCs
// checked), and each record's data parsed as a tensorboard.Event by the classes protoc generated
// from eval/proto/. Fails the test (REQUIRE) on a torn or corrupt record.
#include <catch2/catch.hpp>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "eval/proto/event.pb.h"
#include "nn/atomic_file.h"
#include "nn/crc32c.h"

namespace roadfuse::test {

inline uint64_t read_le(const std::string& bytes, std::size_t at, int n) {
  uint64_t v = 0;
  for (int i = n - 1; i >= 0; --i) v = (v << 8) | static_cast<unsigned char>(bytes[at + static_cast<std::size_t>(i)]);
  return v;
}

inline std::vector<tensorboard::Event> read_events(const std::string& path) {
  const std::string bytes = nn::read_file(path);
  std::vector<tensorboard::Event> events;
  std::size_t at = 0;
  while (at < bytes.size()) {
    INFO(path << ": record " << events.size() << " at byte " << at);
    REQUIRE(at + 12 <= bytes.size());
    const uint64_t length = read_le(bytes, at, 8);
    const uint32_t length_crc = static_cast<uint32_t>(read_le(bytes, at + 8, 4));
    REQUIRE(nn::unmask_crc32c(length_crc) == nn::crc32c(bytes.data() + at, 8));
    REQUIRE(at + 12 + length + 4 <= bytes.size());
    const std::string data = bytes.substr(at + 12, length);
    const uint32_t data_crc = static_cast<uint32_t>(read_le(bytes, at + 12 + length, 4));
    REQUIRE(nn::unmask_crc32c(data_crc) == nn::crc32c(data));
    tensorboard::Event event;
    REQUIRE(event.ParseFromString(data));
    events.push_back(event);
    at += 12 + length + 4;
  }
  return events;
}

// The one events.out.tfevents.* file in `dir`.
inline std::string event_file(const std::string& dir) {
  std::vector<std::string> found;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    if (e.path().filename().string().rfind("events.out.tfevents.", 0) == 0) found.push_back(e.path().string());
  REQUIRE(found.size() == 1);
  return found.front();
}

}  // namespace roadfuse::test
