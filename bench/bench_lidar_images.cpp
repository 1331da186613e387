// LiDAR image timings on one core for the real um_000000 frame (1242x375, 121238 points).
// Prints one JSON line per stage: {"bench":"lidar_images","stage":..,"ms":..,"cpu_ms":..}
// (medians of the runs; ms is wall time, cpu_ms this thread's CPU time), at the image's size and
// on the network's 416x128 grid (data.lidar.resolution "network"). "interpolate" includes its own
// Delaunay triangulation; "total_alt_adi_only" is what an RGB+ADI model's inference makes.
// Usage: bench_lidar_images [KITTI_ROOT [FRAME_ID [RUNS]]]  (default: tests/data/kitti um_000000 20)
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "data/calib.h"
#include "data/delaunay.h"
#include "data/kitti.h"
#include "data/lidar_images.h"
#include "data/pointcloud.h"
#include "data/projection.h"
#include "nn/threads.h"

using namespace roadfuse;

namespace {

// This thread's CPU time: on a loaded shared machine wall time mostly measures the others.
double thread_cpu_ms() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

struct Timing {
  double wall_ms, cpu_ms;
};

// Medians over the runs.
Timing time_median(int runs, const std::function<void()>& work) {
  std::vector<double> wall, cpu;
  for (int r = 0; r < runs; ++r) {
    const auto start = std::chrono::steady_clock::now();
    const double cpu_start = thread_cpu_ms();
    work();
    cpu.push_back(thread_cpu_ms() - cpu_start);
    wall.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count());
  }
  std::sort(wall.begin(), wall.end());
  std::sort(cpu.begin(), cpu.end());
  return {wall[wall.size() / 2], cpu[cpu.size() / 2]};
}

void report(const char* stage, Timing t, size_t points, int width, int height) {
  std::printf("{\"bench\":\"lidar_images\",\"stage\":\"%s\",\"ms\":%.3f,\"cpu_ms\":%.3f,"
              "\"points\":%zu,\"width\":%d,\"height\":%d,\"threads\":1}\n",
              stage, t.wall_ms, t.cpu_ms, points, width, height);
}

}  // namespace

int main(int argc, char** argv) {
  const std::string root = argc > 1 ? argv[1]
      : (std::filesystem::path(__FILE__).parent_path().parent_path() / "tests/data/kitti").string();
  const std::string id = argc > 2 ? argv[2] : "um_000000";
  const int runs = argc > 3 ? std::max(1, std::stoi(argv[3])) : 20;
  nn::set_num_threads(1);
  try {
    const data::KittiLayout layout(root, "training");
    const cv::Mat image = data::read_image(layout.image_path(id));
    const data::Calib calib = data::read_calib(layout.calib_path(id));
    const data::PointCloud cloud = data::read_point_cloud(layout.velodyne_path(id));
    const size_t n = cloud.size();
    // The camera image's grid (data.lidar.resolution "image") and the network's at 416x128
    // ("network"), each stage side by side.
    for (const auto& [width, height] : {std::pair{image.cols, image.rows}, std::pair{416, 128}}) {
      const data::Calib grid_calib = data::calib_for_grid(calib, image.cols, image.rows, width, height);
      data::ProjectedPoints points;
      report("project", time_median(runs, [&] { points = data::project_points(cloud, grid_calib, width, height); }), n, width, height);

      std::vector<double> xs(points.u.begin(), points.u.end()), ys(points.v.begin(), points.v.end());
      data::Triangulation triangulation;
      report("delaunay", time_median(runs, [&] { triangulation = data::delaunay_triangulate(xs, ys); }), n, width, height);

      std::vector<cv::Mat> maps;
      cv::Mat inside;
      report("interpolate_alt_depth_intensity", time_median(runs, [&] {
        data::interpolate_linear(points.u, points.v, {&points.velo_z, &points.cam_z, &points.intensity},
                                 width, height, maps, inside);
      }), n, width, height);
      report("interpolate_alt", time_median(runs, [&] {
        data::interpolate_linear(points.u, points.v, {&points.velo_z}, width, height, maps, inside);
      }), n, width, height);

      cv::Mat filled;
      report("fill_outside_hull", time_median(runs, [&] {
        filled = maps[0].clone();
        data::fill_outside_hull(filled, inside);
      }), n, width, height);

      cv::Mat adi;
      report("adi_r3", time_median(runs, [&] { adi = data::altitude_difference_image(filled, inside, 3); }), n, width, height);

      data::LidarImageOptions options;
      if (width != image.cols || height != image.rows) {
        options.resolution = "network";
        options.grid_width = width;
        options.grid_height = height;
      }
      data::LidarImages images;
      report("total_make_lidar_images", time_median(runs, [&] {
        images = data::make_lidar_images(cloud, calib, image.cols, image.rows, options);
      }), n, width, height);
      report("total_alt_adi_only", time_median(runs, [&] {
        images = data::make_lidar_images(cloud, calib, image.cols, image.rows, options, data::LidarMaps::for_inputs({"rgb", "adi"}));
      }), n, width, height);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_lidar_images: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
