#include "data/projection.h"

#include <cmath>
#include <limits>
#include <stdexcept>

namespace roadfuse::data {

namespace {
// The float nearest to c that still lies in c's pixel [floor(c), floor(c) + 1): rounding to float
// must not move a point onto the next pixel (floor(float(u)) == the pixel it was binned in).
float float_inside_pixel(double c) {
  const double cell = std::floor(c);
  float f = static_cast<float>(c);
  const float upper = std::nextafter(static_cast<float>(cell + 1), static_cast<float>(cell));
  if (f > upper) f = upper;
  if (f < static_cast<float>(cell)) f = static_cast<float>(cell);
  return f;
}
}  // namespace

ProjectedPoints project_points(const PointCloud& cloud, const Calib& calib, int width, int height) {
  if (width <= 0 || height <= 0)
    throw std::runtime_error("project_points: image size " + std::to_string(width) + "x" +
                             std::to_string(height) + " must be positive");
  const Matrix34d to_image = calib.velo_to_image();
  const Eigen::Matrix4d to_camera = calib.velo_to_rect_cam();
  const size_t pixels = static_cast<size_t>(width) * height;
  std::vector<float> nearest_depth(pixels, std::numeric_limits<float>::infinity());
  std::vector<int> nearest_point(pixels, -1);
  std::vector<float> point_u, point_v;  // per pixel, of the winning point
  point_u.resize(pixels);
  point_v.resize(pixels);

  ProjectedPoints out;
  const size_t n = cloud.size();
  const float* p = cloud.xyzi.data();
  for (size_t i = 0; i < n; ++i, p += 4) {
    const double x = p[0], y = p[1], z = p[2];
    const double cam_z = to_camera(2, 0) * x + to_camera(2, 1) * y + to_camera(2, 2) * z + to_camera(2, 3);
    if (!(cam_z > kMinCameraDepth)) continue;  // also drops NaN
    const double w = to_image(2, 0) * x + to_image(2, 1) * y + to_image(2, 2) * z + to_image(2, 3);
    if (!(w > 0)) continue;
    const double u = (to_image(0, 0) * x + to_image(0, 1) * y + to_image(0, 2) * z + to_image(0, 3)) / w;
    const double v = (to_image(1, 0) * x + to_image(1, 1) * y + to_image(1, 2) * z + to_image(1, 3)) / w;
    if (!(u >= 0 && u < width && v >= 0 && v < height)) continue;
    ++out.in_image_count;
    const size_t pixel = static_cast<size_t>(v) * width + static_cast<size_t>(u);
    const float depth = static_cast<float>(cam_z);
    if (depth < nearest_depth[pixel]) {  // ties keep the first point: deterministic
      nearest_depth[pixel] = depth;
      nearest_point[pixel] = static_cast<int>(i);
      point_u[pixel] = float_inside_pixel(u);
      point_v[pixel] = float_inside_pixel(v);
    }
  }
  for (size_t pixel = 0; pixel < pixels; ++pixel) {
    const int i = nearest_point[pixel];
    if (i < 0) continue;
    out.u.push_back(point_u[pixel]);
    out.v.push_back(point_v[pixel]);
    out.cam_z.push_back(nearest_depth[pixel]);
    out.velo_z.push_back(cloud.z(i));
    out.intensity.push_back(cloud.intensity(i));
    out.point_index.push_back(i);
    out.pixel.push_back(static_cast<int>(pixel));
  }
  return out;
}

}  // namespace roadfuse::data
