#pragma once
// KITTI calibration files ("key: v1 v2 ..." per line), as shipped with the road and object
// benchmarks. Rectified camera 2 (left colour) is the camera every LiDAR image is made for.
#include <Eigen/Core>

#include <optional>
#include <string>

namespace roadfuse::data {

using Matrix34d = Eigen::Matrix<double, 3, 4>;

struct Calib {
  Matrix34d P0, P1, P2, P3;     // rectified projection matrices of cameras 0..3
  Eigen::Matrix3d R0_rect;      // rectifying rotation of camera 0
  Matrix34d Tr_velo_to_cam;     // velodyne -> (unrectified) camera 0
  Matrix34d Tr_imu_to_velo;     // IMU -> velodyne
  std::optional<Matrix34d> Tr_cam_to_road;  // rectified camera -> road frame (road benchmark only)

  // P2 * R0_rect(4x4 padded) * Tr_velo_to_cam(4x4 padded): velodyne [x y z 1] -> image2 [u*w v*w w].
  Matrix34d velo_to_image() const;
  // R0_rect(4x4) * Tr_velo_to_cam(4x4): velodyne -> rectified camera 0 coordinates (metres).
  Eigen::Matrix4d velo_to_rect_cam() const;
};

// Throws std::runtime_error naming the file and key on a missing key, a short/long value list
// ("calib/um_000000.txt: key 'P2': expected 12 values, got 11"), a non-numeric or non-finite
// value (nan, inf) or a key that appears twice (of any key, known or not).
// Unknown keys are ignored (KITTI files vary); Tr_cam_to_road is optional.
Calib read_calib(const std::string& path);

// Writes the KITTI text format (%.12e values, keys in KITTI's order) atomically.
void write_calib(const std::string& path, const Calib& calib);

}  // namespace roadfuse::data
