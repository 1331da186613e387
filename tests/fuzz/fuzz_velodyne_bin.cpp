// libFuzzer target: data::read_velodyne_bin on an arbitrary file. Accepted input is exactly
// N*16 bytes and comes back as those N points, bit for bit.
#include <cstring>
#include <exception>

#include "data/pointcloud.h"
#include "tests/fuzz/fuzz_common.h"

using namespace roadfuse;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path =
      fuzz::write_input("cloud.bin", std::string_view(reinterpret_cast<const char*>(data), size));
  data::PointCloud cloud;
  try {
    cloud = data::read_velodyne_bin(path);
  } catch (const std::exception&) {
    return 0;  // rejected: expected
  }
  if (size % 16 != 0) fuzz::invariant_failed("accepted a size that is not a multiple of 16");
  if (cloud.size() != size / 16) fuzz::invariant_failed("point count != size / 16");
  if (size > 0 && std::memcmp(cloud.xyzi.data(), data, size) != 0)
    fuzz::invariant_failed("points differ from the file's bytes");
  return 0;
}
