// libFuzzer target: data::read_pcd on an arbitrary file (ascii and binary PCD headers + data).
#include <exception>

#include "data/pointcloud.h"
#include "tests/fuzz/fuzz_common.h"

using namespace roadfuse;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path =
      fuzz::write_input("cloud.pcd", std::string_view(reinterpret_cast<const char*>(data), size));
  try {
    const data::PointCloud cloud = data::read_pcd(path);
    if (cloud.xyzi.size() % 4 != 0) fuzz::invariant_failed("xyzi is not N*4 floats");
  } catch (const std::exception&) {
    // rejected: expected
  }
  return 0;
}
