#pragma once
// LiDAR -> camera-2 image projection with z-buffering.
//
// Pixel convention: pixel (x, y) covers [x, x+1) x [y, y+1) in the continuous image coordinates
// (u, v) given by P2, so a point is inside a W x H image when 0 <= u < W and 0 <= v < H and it
// belongs to pixel (floor(u), floor(v)); pixel centres are at (x + 0.5, y + 0.5).
// (This criterion reproduces the 18932 in-image points of um_000000 quoted in the sample's
// SOURCE.md; rounding u, v instead gives 18912.)
#include <cstddef>
#include <vector>

#include "data/calib.h"
#include "data/pointcloud.h"

namespace roadfuse::data {

// Points closer than this to the camera plane (rectified camera z, metres) are dropped.
inline constexpr double kMinCameraDepth = 0.1;

struct ProjectedPoints {
  // One entry per kept point: after the depth and image-bounds tests and z-buffering (the point
  // with the smallest camera z wins each pixel). Order: by pixel index y * width + x.
  std::vector<float> u, v;         // continuous image coordinates
  std::vector<float> cam_z;        // rectified camera z (m)
  std::vector<float> velo_z;       // velodyne z (m), the altitude
  std::vector<float> intensity;    // reflectance
  std::vector<int> point_index;    // index into the input cloud
  std::vector<int> pixel;          // y * width + x of the pixel the point landed on
  size_t in_image_count = 0;       // points in front and inside the image, before z-buffering
  size_t size() const { return u.size(); }
};

ProjectedPoints project_points(const PointCloud& cloud, const Calib& calib, int width, int height);

}  // namespace roadfuse::data
