// libFuzzer target: data::read_road_gt (the gt_image_2 PNG decoder) on an arbitrary file. An
// accepted image gives road and valid masks of one size, CV_8U, every value 0 or 1, and was a
// PNG file (read_road_gt checks the signature before OpenCV sees the bytes, so what is fuzzed
// is our checks around libpng, not every codec OpenCV would otherwise try).
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cstring>
#include <exception>

#include "data/kitti.h"
#include "tests/fuzz/fuzz_common.h"

using namespace roadfuse;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path =
      fuzz::write_input("gt.png", std::string_view(reinterpret_cast<const char*>(data), size));
  cv::Mat road, valid;
  try {
    data::read_road_gt(path, road, valid);
  } catch (const std::exception&) {
    return 0;  // rejected: expected (cv::Exception is a std::exception)
  }
  if (road.empty() || road.size() != valid.size() || road.type() != CV_8U || valid.type() != CV_8U)
    fuzz::invariant_failed("road/valid masks of different sizes or types");
  double lo = 0, hi = 0;
  cv::minMaxLoc(road, &lo, &hi);
  if (lo < 0 || hi > 1) fuzz::invariant_failed("road mask value outside {0, 1}");
  cv::minMaxLoc(valid, &lo, &hi);
  if (lo < 0 || hi > 1) fuzz::invariant_failed("valid mask value outside {0, 1}");
  static const unsigned char kPng[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (size < 8 || std::memcmp(data, kPng, 8) != 0) fuzz::invariant_failed("a non-PNG file accepted");
  // KITTI GT is colour (magenta road, red non-road): a grey PNG is not GT.
  cv::Mat raw;
  try {
    raw = cv::imdecode(cv::Mat(1, static_cast<int>(size), CV_8U, const_cast<uint8_t*>(data)),
                       cv::IMREAD_UNCHANGED);
  } catch (const std::exception&) {
    fuzz::invariant_failed("accepted GT does not decode a second time");
  }
  if (!raw.empty() && raw.channels() < 3) fuzz::invariant_failed("1-channel GT PNG accepted");
  return 0;
}
