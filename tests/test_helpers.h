#pragma once
// What the test files share: seeded random values from the project's generator (nn/rng.h),
// the distance between two results, and scratch folders under the temp dir.
// No Catch2 here: a helper that finds bad input throws, which fails the test that called it.
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "nn/rng.h"
#include "nn/tensor.h"

namespace roadfuse::test {

// --- random values (nn::Rng, so the same seed gives the same values on every platform) ---

// n values uniform in [lo, hi), drawn in order.
inline std::vector<float> random_vector(std::size_t n, nn::Rng& rng, float lo = -1.0f, float hi = 1.0f) {
  std::vector<float> v(n);
  for (float& x : v) x = rng.uniform(lo, hi);
  return v;
}

// A tensor of values uniform in [lo, hi), drawn in storage order.
inline nn::Tensor random_tensor(const nn::Shape& shape, nn::Rng& rng, float lo = -1.0f, float hi = 1.0f) {
  nn::Tensor t = nn::Tensor::empty(shape);
  for (int64_t i = 0; i < t.numel(); ++i) t.data()[i] = rng.uniform(lo, hi);
  return t;
}

// The same from a generator of its own: random_tensor(shape, Rng(seed)).
inline nn::Tensor random_tensor(const nn::Shape& shape, uint64_t seed, float lo = -1.0f, float hi = 1.0f) {
  nn::Rng rng(seed);
  return random_tensor(shape, rng, lo, hi);
}

// --- distances between a result and its reference ---

// max |a - b| over two equally long ranges.
inline double max_abs_diff(const float* a, const float* b, std::size_t n) {
  double m = 0.0;
  for (std::size_t i = 0; i < n; ++i) m = std::max(m, std::fabs(double{a[i]} - double{b[i]}));
  return m;
}

// max |a - b| / max |b| (b is the reference), or max |a - b| when b is all zeros.
inline double relative_error(const float* a, const float* b, std::size_t n) {
  double scale = 0.0;
  for (std::size_t i = 0; i < n; ++i) scale = std::max(scale, std::fabs(double{b[i]}));
  const double diff = max_abs_diff(a, b, n);
  return scale > 0.0 ? diff / scale : diff;
}

// The same of two vectors or tensors; throws std::invalid_argument when their sizes or shapes
// differ.
inline std::size_t same_size(const std::vector<float>& a, const std::vector<float>& b) {
  if (a.size() != b.size())
    throw std::invalid_argument(std::to_string(a.size()) + " values against " + std::to_string(b.size()));
  return a.size();
}
inline std::size_t same_size(const nn::Tensor& a, const nn::Tensor& b) {
  if (a.shape() != b.shape()) throw std::invalid_argument("tensors of different shapes");
  return static_cast<std::size_t>(a.numel());
}
inline double max_abs_diff(const std::vector<float>& a, const std::vector<float>& b) {
  return max_abs_diff(a.data(), b.data(), same_size(a, b));
}
inline double max_abs_diff(const nn::Tensor& a, const nn::Tensor& b) {
  return max_abs_diff(a.data(), b.data(), same_size(a, b));
}
inline double relative_error(const std::vector<float>& a, const std::vector<float>& b) {
  return relative_error(a.data(), b.data(), same_size(a, b));
}
inline double relative_error(const nn::Tensor& a, const nn::Tensor& b) {
  return relative_error(a.data(), b.data(), same_size(a, b));
}

// --- scratch folders ---

// <temp>/roadfuse_test_<name>_<pid>, removed if it was there and not created: for code that
// makes its own folder.
inline std::string fresh_path(const std::string& name) {
  const std::filesystem::path p =
      std::filesystem::temp_directory_path() / ("roadfuse_test_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(p);
  return p.string();
}

// The same folder, created empty and left behind after the test (for a look at what it wrote).
inline std::string fresh_dir(const std::string& name) {
  const std::string p = fresh_path(name);
  std::filesystem::create_directories(p);
  return p;
}

// A fresh, empty folder for one test, removed when it goes out of scope. Each one made in a
// process gets its own folder, also under the same name.
struct ScratchDir {
  std::filesystem::path path;
  explicit ScratchDir(const std::string& name = "scratch") {
    static int counter = 0;
    path = fresh_dir(name + "_" + std::to_string(counter++));
  }
  ~ScratchDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
  // The path of `name` inside the folder.
  std::string operator/(const std::string& name) const { return (path / name).string(); }
  // Writes `text` to `name` inside the folder (creating its folders) and returns its path.
  std::string write(const std::string& name, const std::string& text) const {
    const std::filesystem::path p = path / name;
    std::filesystem::create_directories(p.parent_path());
    std::ofstream(p, std::ios::binary) << text;
    return p.string();
  }
};

#ifdef ROADFUSE_TEST_DATA
// --- the real KITTI frame um_000000 in tests/data/kitti (ROADFUSE_TEST_DATA, set by CMake) ---
inline const std::string kKitti = std::string(ROADFUSE_TEST_DATA) + "/kitti";
inline const std::string kRoadCalib = kKitti + "/training/calib/um_000000.txt";
inline const std::string kRoadBin = kKitti + "/training/velodyne/um_000000.bin";
inline const std::string kRoadImage = kKitti + "/training/image_2/um_000000.png";
inline const std::string kRoadGt = kKitti + "/training/gt_image_2/um_road_000000.png";
#endif

// Writes `text` to `path` as is (the folder must exist).
inline void write_text(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

}  // namespace roadfuse::test
