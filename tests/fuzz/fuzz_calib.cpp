// libFuzzer target: data::read_calib on an arbitrary text file. Accepted input must give finite
// matrices, and must not have had a key it reads twice (known violations today, see
// tests/fuzz/known_findings.txt and fuzz_common.h's strict()).
#include <exception>
#include <map>
#include <set>

#include "data/calib.h"
#include "tests/fuzz/fuzz_common.h"

using namespace roadfuse;

namespace {

bool duplicated_key(std::string_view text) {
  static const std::set<std::string, std::less<>> read = {
      "P0", "P1", "P2", "P3", "R0_rect", "Tr_velo_to_cam", "Tr_imu_to_velo", "Tr_cam_to_road"};
  std::map<std::string, int, std::less<>> seen;
  while (!text.empty()) {
    const size_t eol = text.find('\n');
    std::string_view line = text.substr(0, eol);
    text = eol == std::string_view::npos ? std::string_view() : text.substr(eol + 1);
    const size_t colon = line.find(':');
    if (colon == std::string_view::npos) continue;
    std::string_view key = line.substr(0, colon);
    while (!key.empty() && (key.front() == ' ' || key.front() == '\t')) key.remove_prefix(1);
    while (!key.empty() && (key.back() == ' ' || key.back() == '\t')) key.remove_suffix(1);
    if (read.count(key) && ++seen[std::string(key)] > 1) return true;
  }
  return false;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const std::string path = fuzz::write_input("calib.txt", text);
  data::Calib calib;
  try {
    calib = data::read_calib(path);
  } catch (const std::exception&) {
    return 0;  // rejected: expected
  }
  // The derived matrices are what the LiDAR projection uses (finite inputs may still overflow).
  volatile double sink = calib.velo_to_image().sum() + calib.velo_to_rect_cam().sum();
  (void)sink;
  const bool finite = calib.P0.allFinite() && calib.P1.allFinite() && calib.P2.allFinite() &&
                      calib.P3.allFinite() && calib.R0_rect.allFinite() &&
                      calib.Tr_velo_to_cam.allFinite() && calib.Tr_imu_to_velo.allFinite() &&
                      (!calib.Tr_cam_to_road || calib.Tr_cam_to_road->allFinite());
  if (!finite) fuzz::known_violation("calib accepted with a non-finite value");
  if (duplicated_key(text)) fuzz::known_violation("calib accepted with a duplicated key");
  return 0;
}
