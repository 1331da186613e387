#pragma once
// Synthetic KITTI-road-format scenes: the embedded default dataset.
//
// Each frame is one procedurally generated 3-D street scene in velodyne coordinates (x forward,
// y left, z up, LiDAR at the origin). The road plane is the one given by KITTI's Tr_cam_to_road
// of um_000000 (about 1.67 m below the LiDAR), pitched and rolled per frame (slopes), with slight
// undulation on top. The scene holds a road of varying width and curvature (lane markings on
// um/umm frames), side roads, 10-15 cm curbs (lowered at driveways) and sidewalks, parking bays,
// gravel shoulders and grass (often level with the road where there is no curb), embankments
// and bridges whose ground lies metres below the road (the ALT outlier case), cars, people,
// buildings, walls, poles and trees. The camera image is ray-cast through P2 (the KITTI chain
// P2 * R0_rect * Tr_velo_to_cam inverted per pixel) with a sun casting hard shadows, wet and
// repaired asphalt and exposure errors; the 64-beam LiDAR is ray-cast into the same scene from
// the velodyne origin, losing returns as a Velodyne does (dark, far, grazing, glass, wet).
// Pixel (x, y) is the ray through (x + 0.5, y + 0.5), the pixel-centre convention of
// data/projection.h, so every point lies on a surface the image shows.
//
// docs/SYNTH.md lists the realism elements (SynthRealism), their frequencies, parameters and
// reasons, and what each changes in the demo models.
//
// Ground truth: a pixel is road when the camera ray hits the road surface (side roads included)
// or its lane paint (sidewalks, curbs, shoulders, parking bays and driveways are not road). Pixels within `invalid_band_px` (Chebyshev
// distance) of a road/non-road label change are invalid (black), like the thin unlabelled
// borders of KITTI's annotations; everything else is valid non-road (red).
//
// Determinism: frame i is generated from an nn::Rng seeded by mixing (seed, i) only, so the
// files do not depend on the thread count and are byte-identical for the same seed.
#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

#include "data/calib.h"
#include "data/pointcloud.h"

namespace roadfuse::data {

// The realism elements of the scenes (docs/SYNTH.md says what each is, why and what it moves).
// Each is on by default; `roadfuse synth --without NAME[,NAME...]` switches elements off. A scene
// draws the random numbers of every element whether it is on or not, so switching one element
// off changes only what that element renders, never the rest of the scene.
struct SynthRealism {
  // LiDAR as a 64-beam Velodyne sees it.
  bool lidar_range_noise = true;  // Gaussian range noise, sigma SynthOptions::lidar_range_noise_m
  bool lidar_return_loss = true;  // returns lost by received power: dark, far, grazing; glass, wet
  bool lidar_blind_zone = true;   // the ego car's roof and bonnet block the steepest beams
  bool lidar_intensity = true;    // intensity from material, incidence angle and range
  // Places where LiDAR geometry alone is wrong.
  bool flush_verges = true;   // gravel/grass at road height without a kerb
  bool driveways = true;      // lowered kerbs at driveways: sidewalk nearly flush with the road
  bool parking_bays = true;   // parking lanes and bays at road height, not road in the ground truth
  bool slopes = true;         // the road plane pitched and rolled against the calibrated one (ALT)
  bool drops = true;          // embankments and bridges: ground metres below the road (ALT)
  // Places where the camera alone is wrong.
  bool cast_shadows = true;        // hard sun shadows of buildings, trees, poles and cars
  bool road_like_pavements = true; // sidewalks in asphalt close to the road's colour
  bool wet_patches = true;         // darker wet asphalt reflecting the sky and the sun
  bool asphalt_patches = true;     // repairs in darker or lighter asphalt, tar seams
  bool lane_markings = true;       // lane paint on um/umm roads
  bool exposure_extremes = true;   // over- and under-exposed frames (noise rises with gain)
  // Scene variety.
  bool side_roads = true;  // intersections: side roads branching off (road in the ground truth)
  bool people = true;      // pedestrians and cyclists on sidewalks and at the road edge
};

// One row per element of SynthRealism: its name for --without and a one-line description.
struct SynthElement {
  const char* name;
  bool SynthRealism::*flag;
  const char* description;
};
const std::vector<SynthElement>& synth_elements();
// Switches off the named elements ("lidar_return_loss", ...; "all" switches off every one).
// Throws `synth: --without: unknown element "x" (expected one of ...)`.
void disable_synth_elements(SynthRealism& realism, const std::vector<std::string>& names);

// The scene generator's version: raised whenever the bytes written for a given seed and options
// change, so that scripts (scripts/run.sh) regenerate a dataset an earlier roadfuse wrote
// (`roadfuse synth --generator` prints it). 1: the first scenes; 2: the realism elements of
// docs/SYNTH.md; 3: ego-lane ground truth (um_lane_*) beside the unchanged files of 2.
inline constexpr int kSynthGenerator = 3;

struct SynthOptions {
  int frames = 289;
  uint64_t seed = 0;
  int width = 1242, height = 375;  // P0..P3 are scaled from KITTI's 1242x375 intrinsics
  // LiDAR: 64 beams from +2 deg to -24.8 deg (KITTI HDL-64E layout), azimuth step and the
  // horizontal field covered, centred on the camera axis (the camera sees about +-41 deg).
  double lidar_azimuth_step_deg = 0.17;  // ~2100 returns per beam and turn, as KITTI scans hold
  double lidar_azimuth_fov_deg = 100.0;  // 360 for a full sweep (4x bigger .bin files)
  double lidar_range_noise_m = 0.02;     // Gaussian sigma along the beam (HDL-64E: < 2 cm)
  double lidar_dropout = 0.02;           // fraction of returns lost at random, on top of the rest
  double lidar_max_range_m = 120.0;
  double image_noise_sigma = 2.5;        // sensor noise in 8-bit levels at exposure 1
  int invalid_band_px = 1;               // 0 disables the invalid band
  SynthRealism realism;
};

// Material of the surface a ray hit; stored per pixel and per LiDAR point.
enum SurfaceId : uint8_t {
  kSky = 0,
  kRoad = 1,
  kLaneMarking = 2,
  kCurb = 3,
  kSidewalk = 4,
  kGrass = 5,
  kGravel = 6,
  kLowGround = 7,  // embankment/ditch slope and bottom, ground under a bridge
  kCar = 8,
  kBuilding = 9,
  kWall = 10,
  kPole = 11,
  kTrunk = 12,
  kFoliage = 13,
  kRailing = 14,
  kParking = 15,   // parking lane or bay at road height: not road in the ground truth
  kDriveway = 16,  // sidewalk stretch at a lowered kerb
  kPerson = 17,    // pedestrian or cyclist
  kSurfaceCount = 18,
};
const char* surface_name(SurfaceId id);
inline bool is_road_surface(int id) { return id == kRoad || id == kLaneMarking; }

// KITTI's um_000000 calibration (with Tr_cam_to_road) and P0..P3 scaled to a width x height
// image: resizing scales the continuous image coordinates.
Calib kitti_um000000_calib(int width = 1242, int height = 375);

// The road's footprint in velodyne x/y: centre line y = c0 + c1 x + c2 x^2, road where
// |y - centre(x)| <= half_width, for x in [x_begin, x_end], plus the side roads: beyond the
// edge of side `side` (+1 left, -1 right), road where |x - x_centre| <= half_width.
// The ground the road lies on is the plane z = plane_z0 + plane_zx x + plane_zy y (velodyne
// coordinates; the calibrated Tr_cam_to_road plane unless the slopes element tilts it), plus a
// crown and undulation of at most a few centimetres.
struct SynthSideRoad {
  int side = 1;
  double x_centre = 30, half_width = 3;
};
struct SynthRoadGeometry {
  double c0 = 0, c1 = 0, c2 = 0;
  double half_width = 3.5;
  double x_begin = -10, x_end = 200;
  std::vector<SynthSideRoad> side_roads;
  double plane_z0 = -1.7, plane_zx = 0, plane_zy = 0;
  bool contains(double x, double y, double margin = 0.0) const;
  double plane_z(double x, double y) const { return plane_z0 + plane_zx * x + plane_zy * y; }
  double height_above_plane(double x, double y, double z) const { return z - plane_z(x, y); }
};

struct SynthFrame {
  std::string id;        // "um_000000"
  std::string category;  // "um", "umm", "uu"
  Calib calib;
  SynthRoadGeometry road;
  cv::Mat rgb;      // CV_8UC3, BGR
  cv::Mat gt;       // CV_8UC3, BGR in KITTI colours: road (255,0,255), non-road (0,0,255), invalid 0
  // um frames only (empty otherwise): the ego-lane ground truth in the same colours, lane
  // (255,0,255), not lane (0,0,255), invalid where gt is; lane pixels are road pixels of gt.
  cv::Mat lane_gt;
  cv::Mat surface;  // CV_8U SurfaceId the pixel's camera ray hit
  cv::Mat depth;    // CV_32F third coordinate of calib.velo_to_image()*[X 1] at the hit (0: sky)
  cv::Mat shadow;   // CV_8U 1 where the sun faces the surface but an object blocks it (cast shadow)
  PointCloud cloud;                    // velodyne points as written to velodyne/<id>.bin
  std::vector<uint8_t> point_surface;  // SurfaceId each point was reflected by
};

// Frame ids for a dataset of `frames` frames: um_, umm_ and uu_ in KITTI's 95:96:98 proportions,
// each numbered from 000000. Index i of the result is frame i.
std::vector<std::string> synthetic_frame_ids(int frames);

// Renders frame `index` (0 <= index < options.frames) in memory.
SynthFrame render_synthetic_frame(const SynthOptions& options, int index);

// Writes out_dir/training/{image_2,gt_image_2,calib,velodyne}/ in the KITTI road layout
// (<id>.png, <cat>_road_<num>.png, <id>.txt, <id>.bin; um frames also um_lane_<num>.png, as
// KITTI), frames in parallel (OpenMP).
// Throws std::runtime_error naming the file on a write failure or bad options.
void write_synthetic_dataset(const std::string& out_dir, const SynthOptions& options);

}  // namespace roadfuse::data
