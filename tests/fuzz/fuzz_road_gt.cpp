// libFuzzer target: data::read_road_gt (the gt_image_2 PNG decoder) on an arbitrary file. An
// accepted image gives road and valid masks of one size, CV_8U, every value 0 or 1, and was a
// colour image.
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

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
  // KITTI GT is colour (magenta road, red non-road): a grey image decoded to BGR is not GT (known
  // violation today, see tests/fuzz/known_findings.txt).
  const cv::Mat raw = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (!raw.empty() && raw.channels() < 3) fuzz::known_violation("1-channel GT PNG accepted");
  return 0;
}
