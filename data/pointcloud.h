#pragma once
// LiDAR point clouds: KITTI velodyne .bin (float32 x y z intensity, little-endian) and PCD.
#include <cstddef>
#include <string>
#include <vector>

namespace roadfuse::data {

struct PointCloud {
  std::vector<float> xyzi;  // N*4: x, y, z (metres, velodyne frame), intensity ([0, 1] in KITTI)
  bool has_intensity = true;  // false: a PCD without an intensity field (the intensities are 0)
  size_t size() const { return xyzi.size() / 4; }
  float x(size_t i) const { return xyzi[4 * i]; }
  float y(size_t i) const { return xyzi[4 * i + 1]; }
  float z(size_t i) const { return xyzi[4 * i + 2]; }
  float intensity(size_t i) const { return xyzi[4 * i + 3]; }
};

// What a point read from a file may hold; anything else is an error naming the file, the point
// index and the field ("velodyne/um_000000.bin: point 17: intensity is nan"), where it is read.
// Coordinates: finite and |x|, |y|, |z| <= 1000 m (the HDL-64E of KITTI ranges to ~120 m; a
// kilometre leaves room for any vehicle LiDAR and still rejects garbage such as floats scaled
// by 1e36). Intensity: finite and |i| <= 65535 (KITTI's is in [0, 1]; other sensors report
// up to 8 or 16 bits).
inline constexpr float kMaxPointCoordinate = 1000.0f;
inline constexpr float kMaxPointIntensity = 65535.0f;

// A size that is not a multiple of 16 bytes is an error naming the file.
PointCloud read_velodyne_bin(const std::string& path);
void write_velodyne_bin(const std::string& path, const PointCloud& cloud);  // atomic

// PCD v0.7 (and older headers without VERSION): DATA ascii or binary, fields x y z and an
// optional intensity (any order, other fields skipped), TYPE F with SIZE 4 or 8, COUNT 1 for
// x/y/z/intensity. Without an intensity field the intensity is 0 and has_intensity false. binary_compressed and
// malformed headers are errors naming the file and the field. POINTS must equal WIDTH x HEIGHT
// when both are given and must fit the bytes after the header (checked before allocating).
PointCloud read_pcd(const std::string& path);

// The intensity rule for a model that reads the "intensity" input (load_frame checks it then):
// the cloud must have an intensity field and every intensity must lie in [0, 1] (KITTI's
// reflectance); else an error naming the file (and the first point outside, with its value).
// Every intensity 0 is allowed but warned about on std::cerr, naming the file; the warning's
// text is returned ("" when there is none).
std::string check_intensity(const std::string& path, const PointCloud& cloud);

// By extension: ".bin" -> read_velodyne_bin, ".pcd" -> read_pcd, anything else is an error.
PointCloud read_point_cloud(const std::string& path);

}  // namespace roadfuse::data
