#include "data/lidar_images.h"

#include "data/kitti.h"

#include "data/delaunay.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <limits>
#include <stdexcept>

namespace roadfuse::data {

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

struct Vertex2 {
  double x, y;
};

// x where the segment p-q crosses the horizontal line y; endpoints are ordered canonically so
// two triangles sharing the edge compute bit-identical spans (no cracks, no gaps).
inline void edge_crossing(Vertex2 p, Vertex2 q, double y, double& lo, double& hi) {
  if (p.y > q.y || (p.y == q.y && p.x > q.x)) std::swap(p, q);
  if (y < p.y || y > q.y) return;
  if (p.y == q.y) {
    lo = std::min(lo, p.x);
    hi = std::max(hi, q.x);
    return;
  }
  const double x = p.x + (y - p.y) * (q.x - p.x) / (q.y - p.y);
  lo = std::min(lo, x);
  hi = std::max(hi, x);
}

// For each pixel, the row in its column whose value fills it (itself when inside; -1 when
// the column has no inside pixel).
std::vector<int> nearest_inside_row(const cv::Mat& inside) {
  const int width = inside.cols, height = inside.rows;
  std::vector<int> above(static_cast<size_t>(width) * height), source(above.size());
  std::vector<int> last(width, -1);
  for (int y = 0; y < height; ++y) {
    const uint8_t* in = inside.ptr<uint8_t>(y);
    int* row = above.data() + static_cast<size_t>(y) * width;
    for (int x = 0; x < width; ++x) {
      if (in[x]) last[x] = y;
      row[x] = last[x];
    }
  }
  std::fill(last.begin(), last.end(), -1);
  for (int y = height - 1; y >= 0; --y) {
    const uint8_t* in = inside.ptr<uint8_t>(y);
    const int* up = above.data() + static_cast<size_t>(y) * width;
    int* row = source.data() + static_cast<size_t>(y) * width;
    for (int x = 0; x < width; ++x) {
      if (in[x]) last[x] = y;
      const int below = last[x];
      if (up[x] < 0) row[x] = below;
      else if (below < 0) row[x] = up[x];
      else row[x] = (y - up[x] <= below - y) ? up[x] : below;  // ties take the pixel above
    }
  }
  return source;
}

// Nearest column (ties: the left one) that has an inside pixel, per column; -1 if none at all.
std::vector<int> nearest_inside_column(const cv::Mat& inside) {
  const int width = inside.cols;
  std::vector<uint8_t> has(width, 0);
  for (int y = 0; y < inside.rows; ++y) {
    const uint8_t* in = inside.ptr<uint8_t>(y);
    for (int x = 0; x < width; ++x) has[x] |= in[x];
  }
  std::vector<int> left(width, -1), result(width, -1);
  for (int x = 0, last = -1; x < width; ++x) {
    if (has[x]) last = x;
    left[x] = last;
  }
  for (int x = width - 1, next = -1; x >= 0; --x) {
    if (has[x]) next = x;
    if (left[x] < 0) result[x] = next;
    else if (next < 0) result[x] = left[x];
    else result[x] = (x - left[x] <= next - x) ? left[x] : next;
  }
  return result;
}

void fill_with_sources(cv::Mat& map, const cv::Mat& inside, const std::vector<int>& source_row,
                       const std::vector<int>& source_column) {
  const int width = map.cols, height = map.rows;
  for (int y = 0; y < height; ++y) {
    const uint8_t* in = inside.ptr<uint8_t>(y);
    float* out = map.ptr<float>(y);
    const int* rows = source_row.data() + static_cast<size_t>(y) * width;
    for (int x = 0; x < width; ++x)
      if (!in[x] && rows[x] >= 0) out[x] = map.ptr<float>(rows[x])[x];
  }
  // Whole columns outside the hull copy the (already filled) nearest column that has one.
  for (int x = 0; x < width; ++x) {
    const int from = source_column[x];
    if (from == x) continue;
    for (int y = 0; y < height; ++y) {
      float* row = map.ptr<float>(y);
      row[x] = from < 0 ? 0.0f : row[from];
    }
  }
}

void check_alt_and_valid(const cv::Mat& alt, const cv::Mat& valid, int radius) {
  if (alt.type() != CV_32F || valid.type() != CV_8U || alt.size() != valid.size())
    throw std::runtime_error("altitude_difference_image: expected CV_32F alt and CV_8U valid of "
                             "the same size");
  if (radius < 1) throw std::runtime_error("altitude_difference_image: radius " +
                                           std::to_string(radius) + " must be >= 1");
}

}  // namespace

void interpolate_linear(const std::vector<float>& u, const std::vector<float>& v,
                        const std::vector<const std::vector<float>*>& values, int width,
                        int height, std::vector<cv::Mat>& out, cv::Mat& inside) {
  const size_t n = u.size();
  if (v.size() != n) throw std::runtime_error("interpolate_linear: u and v differ in length");
  for (const auto* channel : values)
    if (channel->size() != n)
      throw std::runtime_error("interpolate_linear: a value channel has " +
                               std::to_string(channel->size()) + " entries, expected " +
                               std::to_string(n));
  const int channels = static_cast<int>(values.size());
  out.assign(channels, cv::Mat());
  for (auto& m : out) m = cv::Mat(height, width, CV_32F, cv::Scalar(kNaN));
  inside = cv::Mat::zeros(height, width, CV_8U);
  if (n < 3) return;

  std::vector<double> xs(u.begin(), u.end()), ys(v.begin(), v.end());
  const Triangulation triangulation = delaunay_triangulate(xs, ys);

  std::vector<double> coef_x(channels), coef_y(channels), base(channels);
  std::vector<float*> rows(channels);
  for (size_t t = 0; t < triangulation.triangles.size(); t += 3) {
    const int ia = triangulation.triangles[t], ib = triangulation.triangles[t + 1],
              ic = triangulation.triangles[t + 2];
    const Vertex2 a{u[ia], v[ia]}, b{u[ib], v[ib]}, c{u[ic], v[ic]};
    const double abx = b.x - a.x, aby = b.y - a.y, acx = c.x - a.x, acy = c.y - a.y;
    const double det = abx * acy - acx * aby;
    if (std::abs(det) < 1e-12) continue;  // no area: nothing to rasterise
    // Each channel is a plane over the triangle: f(x, y) = base + coef_x * x + coef_y * y.
    for (int k = 0; k < channels; ++k) {
      const std::vector<float>& f = *values[k];
      const double dfb = double(f[ib]) - f[ia], dfc = double(f[ic]) - f[ia];
      coef_x[k] = (dfb * acy - dfc * aby) / det;
      coef_y[k] = (abx * dfc - acx * dfb) / det;
      base[k] = f[ia] - coef_x[k] * a.x - coef_y[k] * a.y;
    }
    const double top = std::min({a.y, b.y, c.y}), bottom = std::max({a.y, b.y, c.y});
    const int y_begin = std::max(0, static_cast<int>(std::ceil(top - 0.5)));
    const int y_end = std::min(height - 1, static_cast<int>(std::floor(bottom - 0.5)));
    for (int y = y_begin; y <= y_end; ++y) {
      const double yc = y + 0.5;
      double lo = std::numeric_limits<double>::infinity(), hi = -lo;
      edge_crossing(a, b, yc, lo, hi);
      edge_crossing(b, c, yc, lo, hi);
      edge_crossing(c, a, yc, lo, hi);
      if (!(lo <= hi)) continue;
      const int x_begin = std::max(0, static_cast<int>(std::ceil(lo - 0.5)));
      const int x_end = std::min(width - 1, static_cast<int>(std::floor(hi - 0.5)));
      if (x_begin > x_end) continue;
      uint8_t* in = inside.ptr<uint8_t>(y);
      for (int x = x_begin; x <= x_end; ++x) in[x] = 1;
      for (int k = 0; k < channels; ++k) {
        float* row = out[k].ptr<float>(y);
        const double row_base = base[k] + coef_y[k] * yc;
        const double cx = coef_x[k];
        for (int x = x_begin; x <= x_end; ++x) row[x] = static_cast<float>(row_base + cx * (x + 0.5));
      }
    }
  }
}

void fill_outside_hull(cv::Mat& map, const cv::Mat& inside) {
  if (map.type() != CV_32F || inside.type() != CV_8U || map.size() != inside.size())
    throw std::runtime_error("fill_outside_hull: expected CV_32F map and CV_8U mask of one size");
  fill_with_sources(map, inside, nearest_inside_row(inside), nearest_inside_column(inside));
}

cv::Mat altitude_difference_image(const cv::Mat& alt, const cv::Mat& valid, int radius) {
  check_alt_and_valid(alt, valid, radius);
  const int width = alt.cols, height = alt.rows, side = 2 * radius + 1;
  // Invalid pixels contribute nothing: their altitude is zeroed (NaN-safe) and their weight is 0.
  cv::Mat weight(height, width, CV_32F), z(height, width, CV_32F);
  std::vector<uint8_t> row_has_valid(height, 0);
  for (int y = 0; y < height; ++y) {
    const uint8_t* in = valid.ptr<uint8_t>(y);
    const float* a = alt.ptr<float>(y);
    float* w = weight.ptr<float>(y);
    float* zz = z.ptr<float>(y);
    for (int x = 0; x < width; ++x) {
      w[x] = in[x] ? 1.0f : 0.0f;
      zz[x] = in[x] ? a[x] : 0.0f;
      row_has_valid[y] |= in[x];
    }
  }
  std::vector<float> inverse_distance(side * side);
  for (int dy = -radius; dy <= radius; ++dy)
    for (int dx = -radius; dx <= radius; ++dx)
      inverse_distance[(dy + radius) * side + dx + radius] =
          (dx == 0 && dy == 0) ? 0.0f : static_cast<float>(1.0 / std::sqrt(double(dx * dx + dy * dy)));

  cv::Mat adi = cv::Mat::zeros(height, width, CV_32F);
  std::vector<float> sum(width), count(width);
  for (int y = 0; y < height; ++y) {
    if (!row_has_valid[y]) continue;
    std::fill(sum.begin(), sum.end(), 0.0f);
    std::fill(count.begin(), count.end(), 0.0f);
    const float* zp = z.ptr<float>(y);
    for (int dy = -radius; dy <= radius; ++dy) {
      const int yn = y + dy;
      if (yn < 0 || yn >= height || !row_has_valid[yn]) continue;
      const float* zn_row = z.ptr<float>(yn);
      const float* wn_row = weight.ptr<float>(yn);
      for (int dx = -radius; dx <= radius; ++dx) {
        if (dx == 0 && dy == 0) continue;
        const float inv = inverse_distance[(dy + radius) * side + dx + radius];
        const int x_begin = std::max(0, -dx), x_end = std::min(width, width - dx);
        const float* zn = zn_row + dx;
        const float* wn = wn_row + dx;
        float* s = sum.data();
        float* c = count.data();
        for (int x = x_begin; x < x_end; ++x) {
          s[x] += std::abs(zp[x] - zn[x]) * (wn[x] * inv);
          c[x] += wn[x];
        }
      }
    }
    const float* wp = weight.ptr<float>(y);
    float* out = adi.ptr<float>(y);
    for (int x = 0; x < width; ++x)
      out[x] = (wp[x] > 0 && count[x] > 0) ? sum[x] / count[x] : 0.0f;
  }
  return adi;
}

cv::Mat altitude_difference_image_reference(const cv::Mat& alt, const cv::Mat& valid, int radius) {
  check_alt_and_valid(alt, valid, radius);
  cv::Mat adi = cv::Mat::zeros(alt.size(), CV_32F);
  for (int y = 0; y < alt.rows; ++y)
    for (int x = 0; x < alt.cols; ++x) {
      if (!valid.at<uint8_t>(y, x)) continue;
      double total = 0;
      int neighbours = 0;
      for (int ny = y - radius; ny <= y + radius; ++ny)
        for (int nx = x - radius; nx <= x + radius; ++nx) {
          if (ny < 0 || nx < 0 || ny >= alt.rows || nx >= alt.cols) continue;
          if ((ny == y && nx == x) || !valid.at<uint8_t>(ny, nx)) continue;
          const double distance = std::hypot(double(nx - x), double(ny - y));
          total += std::abs(double(alt.at<float>(y, x)) - alt.at<float>(ny, nx)) / distance;
          ++neighbours;
        }
      if (neighbours > 0) adi.at<float>(y, x) = static_cast<float>(total / neighbours);
    }
  return adi;
}

std::string lidar_images_key(const LidarImageOptions& options) {
  char key[160];
  std::snprintf(key, sizeof key, "adi_radius=%d alt_clip_percentile=%.17g resolution=%s grid=%dx%d",
                options.adi_radius, options.alt_clip_percentile, options.resolution.c_str(),
                options.grid_width, options.grid_height);
  std::string out = key;
  // Only in BEV, so the keys of perspective options stay as they were.
  if (options.view != "perspective") {
    char bev[64];
    std::snprintf(bev, sizeof bev, " view=%s cell=%.17g", options.view.c_str(), options.bev_cell_m);
    out += bev;
  }
  return out;
}

LidarMaps LidarMaps::for_inputs(const std::vector<std::string>& modalities) {
  auto has = [&](const char* name) { return std::find(modalities.begin(), modalities.end(), name) != modalities.end(); };
  LidarMaps m;
  m.adi = has("adi");
  m.alt = has("alt");
  m.depth = has("depth");
  m.intensity = has("intensity");
  m.model_reads_intensity = m.intensity || has("lidar_bev");
  return m;
}

Calib calib_for_grid(const Calib& calib, int width, int height, int grid_width, int grid_height) {
  // Continuous image coordinates scale by grid / image: pixel x of the image, [x, x + 1), lands
  // on [x * sx, (x + 1) * sx) of the grid, the mapping of cv::resize.
  Calib out = calib;
  out.P2.row(0) *= double(grid_width) / width;
  out.P2.row(1) *= double(grid_height) / height;
  return out;
}

LidarImages make_lidar_images(const PointCloud& cloud, const Calib& calib, int width, int height,
                              const LidarImageOptions& options, const LidarMaps& wanted) {
  if (options.alt_clip_percentile < 0 || options.alt_clip_percentile > 100)
    throw std::runtime_error("lidar images: alt_clip_percentile " +
                             std::to_string(options.alt_clip_percentile) + ": expected 0..100");
  Calib grid_calib = calib;
  if (options.resolution == "network") {
    if (options.grid_width <= 0 || options.grid_height <= 0)
      throw std::logic_error("lidar images: resolution \"network\" without the network's grid "
                             "(data::lidar_image_options fills it from data.width and data.height)");
    grid_calib = calib_for_grid(calib, width, height, options.grid_width, options.grid_height);
    width = options.grid_width;
    height = options.grid_height;
  } else if (options.resolution != "image") {
    throw std::runtime_error("lidar images: resolution \"" + options.resolution +
                             "\": expected \"image\" or \"network\"");
  }
  // The maps, the z-buffer and the interpolation's buffers: about 40 bytes a pixel.
  check_image_size(width, height,
                   options.resolution == "network"
                       ? "lidar images: the grid (data.width x data.height, or lidar-images --grid)"
                       : "lidar images: the image",
                   40);
  LidarImages images;
  images.points = project_points(cloud, grid_calib, width, height);
  const ProjectedPoints& points = images.points;

  images.sparse_alt = cv::Mat(height, width, CV_32F, cv::Scalar(kNaN));
  float* sparse = images.sparse_alt.ptr<float>(0);
  for (size_t i = 0; i < points.size(); ++i) sparse[points.pixel[i]] = points.velo_z[i];

  std::vector<float> altitude = points.velo_z;
  if (options.alt_clip_percentile > 0 && !altitude.empty()) {
    std::vector<float> sorted = altitude;
    const size_t rank = static_cast<size_t>(
        std::floor(options.alt_clip_percentile / 100.0 * double(sorted.size() - 1)));
    std::nth_element(sorted.begin(), sorted.begin() + rank, sorted.end());
    const float floor_z = sorted[rank];
    for (float& z : altitude) z = std::max(z, floor_z);
  }

  // The maps asked for, as channels of one interpolation (each channel on its own).
  std::vector<const std::vector<float>*> values;
  std::vector<cv::Mat*> targets;
  if (wanted.alt || wanted.adi) values.push_back(&altitude), targets.push_back(&images.alt);
  if (wanted.depth) values.push_back(&points.cam_z), targets.push_back(&images.depth);
  if (wanted.intensity) values.push_back(&points.intensity), targets.push_back(&images.intensity);
  std::vector<cv::Mat> maps;
  interpolate_linear(points.u, points.v, values, width, height, maps, images.valid);
  const std::vector<int> source_row = nearest_inside_row(images.valid);
  const std::vector<int> source_column = nearest_inside_column(images.valid);
  for (std::size_t k = 0; k < maps.size(); ++k) {
    fill_with_sources(maps[k], images.valid, source_row, source_column);
    *targets[k] = maps[k];
  }
  if (wanted.adi) images.adi = altitude_difference_image(images.alt, images.valid, options.adi_radius);
  return images;
}

}  // namespace roadfuse::data

namespace roadfuse::data {

std::string warn_if_no_lidar_coverage(const std::string& frame, const std::string& cloud_path,
                                      const PointCloud& cloud, const LidarImages& images) {
  if (!images.valid.empty() && cv::countNonZero(images.valid) > 0) return {};
  std::string why;
  if (cloud.size() == 0)
    why = cloud_path + " has 0 points";
  else
    why = std::to_string(images.points.in_image_count) + " of the " +
          std::to_string(cloud.size()) + " points of " + cloud_path + " project into the image (" +
          std::to_string(images.points.size()) + " kept, 3 non-collinear needed)";
  why = "frame " + frame + ": " + why + "; its LiDAR maps (alt, adi, depth, intensity) are all zero";
  std::cerr << ("roadfuse: warning: " + why + "\n");
  return why;
}

}  // namespace roadfuse::data
