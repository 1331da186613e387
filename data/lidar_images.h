#pragma once
// Dense LiDAR images in the camera-2 view (thesis section 3.2): ALT (altitude), ADI (altitude
// difference, thesis eq. 3.4), DEPTH (camera z) and INTENSITY, plus the frame loader that puts
// them together with the RGB image and road ground truth.
//
// Densification: the z-buffered projected points (data/projection.h) are triangulated
// (Delaunay, data/delaunay.h; cv::Subdiv2D is its test oracle) at their continuous (u, v); each pixel centre (x + 0.5, y + 0.5) inside
// a triangle gets the barycentric (linear) interpolation of the vertex values. This is the
// semantics of scipy.interpolate.griddata(method='linear') evaluated at the pixel centres.
//
// Outside the convex hull (mostly the top of the image) `valid` is 0 and every map is filled
// with the value of the nearest inside pixel in the same column (the hull is convex, so that is
// the hull's top or bottom pixel of the column); columns that miss the hull entirely copy the
// nearest column that has one. With fewer than 3 non-collinear points every map is 0.
// ADI is 0 outside the hull.
#include <opencv2/core.hpp>

#include <string>
#include <vector>

#include "data/calib.h"
#include "data/frame.h"
#include "data/pointcloud.h"
#include "data/projection.h"

namespace roadfuse::data {

struct LidarImageOptions {
  int adi_radius = 3;  // ADI window is (2r+1)^2 (7x7 as PLARD)
  // Outlier rule for points far below the road (e.g. under a bridge): when > 0, velodyne z of
  // the projected points below this percentile (0..100) of their z is raised to it before the
  // ALT is interpolated. Off (0) by default. Only the ALT (and so the ADI) is affected.
  double alt_clip_percentile = 0;
  // Which pixel grid the maps are made on (data.lidar.resolution):
  // - "image" (the default, as the thesis): the camera image's. The data pipeline then shrinks
  //   the maps to the network's size by area averaging, as it does the image.
  // - "network": the network's (data.width x data.height), directly. The points are projected
  //   with P2's first two rows scaled by grid / image size, so a map pixel covers the part of the
  //   scene its network pixel does; the ADI window and distances are in grid pixels. This costs
  //   about grid / image of the pixel work (1/9 at 416x128 from 1242x375), and the maps are not
  //   the shrunk "image" ones: a model runs with the setting it was trained with (its checkpoint
  //   holds it).
  // The grid is grid_width x grid_height; lidar_image_options (data/options.h) fills it from a
  // DataOptions. make_lidar_images refuses "network" without a grid, so no caller can make
  // image-size maps for a model that was trained on network-size ones by forgetting it.
  std::string resolution = "image";
  int grid_width = 0, grid_height = 0;
  // How the ADI enters the network (data.lidar.adi_scale; normalize_modality). It does not change
  // the maps make_lidar_images makes, only their normalisation, so lidar_images_key leaves it out.
  // - "linear" (the default): min(adi / 0.2 m, 1).
  // - "log": min(ln(1 + adi / 2 mm) / ln(1 + 100), 1), the same 0.2 m saturation. On the road
  //   the ADI is a few millimetres per pixel and beside it a few centimetres; "linear" puts both
  //   below 0.05, 10-50x under the RGB channels' contrasts, and "log" spreads them over about
  //   0.06-0.7 (docs/SYNTH.md, "ADI on a log scale").
  std::string adi_scale = "linear";
  // data.view and data.bev.cell_m (lidar_image_options copies them): with "bev", load_frame
  // returns the frame in the devkit's bird's-eye grid (data/bev.h): the image, the ground truth
  // and the perspective LiDAR maps warped through the road plane as the devkit warps results,
  // and the BEV grid's maps (make_lidar_bev) under their modality names.
  std::string view = "perspective";
  double bev_cell_m = 0.05;
};

// A string that is equal for two option sets exactly when they make the same maps of a frame
// (every field, the grid included): loaders that share frames between models group by it.
std::string lidar_images_key(const LidarImageOptions& options);

struct LidarImages {
  cv::Mat sparse_alt;  // CV_32F, velodyne z at the pixel of each kept point, NaN elsewhere
  cv::Mat alt;         // CV_32F, m (velodyne z), dense
  cv::Mat adi;         // CV_32F, m per pixel, dense, 0 outside the hull
  cv::Mat depth;       // CV_32F, m (rectified camera z), dense
  cv::Mat intensity;   // CV_32F, reflectance, dense
  cv::Mat valid;       // CV_8U, 1 inside the convex hull of the projected points
  ProjectedPoints points;  // the z-buffered points the maps were made from
};

// Which dense maps make_lidar_images makes; the others stay empty (each map is computed on its
// own, so a map is the same whether or not the others are made). The ADI needs the ALT, which
// is then made too. Inference asks for its model's inputs only (for_inputs).
struct LidarMaps {
  bool alt = true, adi = true, depth = true, intensity = true;
  // A model reads the intensity (for_inputs with "intensity"): load_frame then applies the
  // intensity rules to the point cloud (data/pointcloud.h check_intensity). Making the map alone
  // (the default, every map) does not.
  bool model_reads_intensity = false;
  static LidarMaps for_inputs(const std::vector<std::string>& modalities);
};

// `calib` with P2's first two rows scaled by grid / image size: it projects into a
// grid_width x grid_height grid what `calib` projects into a width x height image (the grid of
// LidarImageOptions::resolution "network").
Calib calib_for_grid(const Calib& calib, int width, int height, int grid_width, int grid_height);

// `width` x `height` is the camera image's size; the maps are that size, or the grid of
// options.resolution "network".
LidarImages make_lidar_images(const PointCloud& cloud, const Calib& calib, int width, int height,
                              const LidarImageOptions& options = {}, const LidarMaps& maps = {});

// When `images` has no LiDAR coverage at all (valid is 0 everywhere: an empty point cloud, or
// fewer than 3 non-collinear points project into the image), every map is all zero. That is
// not an error (a frame may lack a scan), but it is not silent either: this writes one warning
// line to std::cerr naming the frame and the point cloud file, and returns that line's reason
// (empty when the frame is covered). `--strict` makes it an error (DataOptions::strict).
std::string warn_if_no_lidar_coverage(const std::string& frame, const std::string& cloud_path,
                               const PointCloud& cloud, const LidarImages& images);

// Linear interpolation over the Delaunay triangulation of (u[i], v[i]), evaluated at pixel
// centres of a width x height grid, for each channel values[c] (values[c][i] belongs to point i).
// out[c] is CV_32F with NaN outside the convex hull; inside is CV_8U 0/1. Duplicate (u, v)
// keep the first point.
void interpolate_linear(const std::vector<float>& u, const std::vector<float>& v,
                        const std::vector<const std::vector<float>*>& values, int width,
                        int height, std::vector<cv::Mat>& out, cv::Mat& inside);

// Replaces the pixels with inside == 0 by the column fill described at the top of this file.
void fill_outside_hull(cv::Mat& map, const cv::Mat& inside);

// Thesis eq. 3.4 on a dense ALT: V(p) = (1/M) sum_n |Z(p) - Z(n)| / ||p - n|| over neighbours
// n != p with valid(n) == 1 in the (2r+1)^2 window (clipped at the image border); M is their
// count. V = 0 where valid(p) == 0 or M == 0. The fast version is tight row loops with a
// precomputed 1/||p - n|| table; the reference is the plain definition (the test oracle).
cv::Mat altitude_difference_image(const cv::Mat& alt, const cv::Mat& valid, int radius);
cv::Mat altitude_difference_image_reference(const cv::Mat& alt, const cv::Mat& valid, int radius);

// Maps a raw modality to the network's input range, CV_32F (raw values stay raw in Frame):
//   "alt":       (z + 3) / 6            velodyne z in [-3, 3] m -> [0, 1] (road ~ 0.21)
//   "adi":       min(adi / 0.2, 1)      0.2 m per pixel and more saturate at 1; with
//                options.adi_scale "log": min(ln(1 + adi / 0.002) / ln(101), 1)
//   "depth":     depth / 80             0..80 m -> [0, 1]
//   "intensity": unchanged              KITTI reflectance is already in [0, 1]
//   "rgb":       CV_8UC3 BGR -> CV_32FC3 RGB / 255
// (the rows of data/modality.h). Unknown modalities and wrong input types are errors naming the
// modality. Only "adi" reads `options` (adi_scale).
cv::Mat normalize_modality(const std::string& modality, const cv::Mat& raw,
                           const LidarImageOptions& options = {});

// Reads ROOT/<split>/ frame `id`: rgb, road/valid when gt_image_2 has it (size must match the
// image), calib, point cloud (.bin or .pcd) and the lidar maps "alt", "adi", "depth",
// "intensity" with lidar_valid. Errors name the offending file; a frame without LiDAR coverage
// loads with all-zero maps, a warning on stderr (warn_if_no_lidar_coverage) and the reason in
// Frame::lidar_warning.
// With `timing`, the wall seconds of reading the files (image, GT, calib, point cloud) and of
// making the LiDAR images (projection, ALT/ADI/depth) are stored there.
struct LoadTiming {
  double read = 0, lidar = 0;
};
struct LoadOptions {
  bool ground_truth = true;  // read gt_image_2 when the frame has one (inference does not)
  LidarMaps maps;            // Frame::lidar holds these only
  LoadTiming* timing = nullptr;
};
Frame load_frame(const std::string& root, const std::string& split, const std::string& id,
                 const LidarImageOptions& options = {}, const LoadOptions& load = {});

}  // namespace roadfuse::data
