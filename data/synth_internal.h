#pragma once
// Internals of the synthetic scenes of data/synth.h, shared by the files that implement them:
//   synth_scene.cpp    the random scene: ground height field, road, objects, light (make_scene)
//   synth_raycast.cpp  rays against a scene: the nearest hit (trace) and sun shadows
//   synth_camera.cpp   the camera image (shading) and its ground truth
//   synth_lidar.cpp    the 64-beam LiDAR scan
//   synth.cpp          the public entry points; render_synthetic_frame runs the steps above
// Not part of the public API: only data/synth*.cpp include this.
#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include "data/calib.h"
#include "data/synth.h"
#include "nn/rng.h"

namespace roadfuse::data::synth_detail {

using Vec3 = Eigen::Vector3d;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kPi = std::numbers::pi;

// ---------------------------------------------------------------------------------------------
// Hash noise and random draws. Inline, as in the one-file version: the ray march calls them per
// step, and with -march=native an inlined multiply-add may be fused, so an out-of-line copy
// could change the bytes.

inline uint64_t splitmix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

inline uint32_t hash3(int32_t a, int32_t b, uint32_t salt) {
  uint64_t h = splitmix64((static_cast<uint64_t>(static_cast<uint32_t>(a)) << 32) ^
                          static_cast<uint32_t>(b) ^ (static_cast<uint64_t>(salt) << 17));
  return static_cast<uint32_t>(h ^ (h >> 32));
}
inline double hash_unit(int32_t a, int32_t b, uint32_t salt) { return hash3(a, b, salt) * (1.0 / 4294967296.0); }

// Smooth value noise in [0, 1) with the given cell size (metres).
inline double value_noise(double x, double y, double cell, uint32_t salt) {
  const double fx = x / cell, fy = y / cell;
  const double gx = std::floor(fx), gy = std::floor(fy);
  const int32_t ix = static_cast<int32_t>(gx), iy = static_cast<int32_t>(gy);
  double tx = fx - gx, ty = fy - gy;
  tx = tx * tx * (3 - 2 * tx);
  ty = ty * ty * (3 - 2 * ty);
  const double a = hash_unit(ix, iy, salt), b = hash_unit(ix + 1, iy, salt);
  const double c = hash_unit(ix, iy + 1, salt), d = hash_unit(ix + 1, iy + 1, salt);
  return (a + (b - a) * tx) + ((c + (d - c) * tx) - (a + (b - a) * tx)) * ty;
}

inline double smoothstep(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

struct Rgb {
  double r = 0, g = 0, b = 0;
};
inline Rgb operator*(const Rgb& a, double s) { return {a.r * s, a.g * s, a.b * s}; }
inline Rgb operator*(const Rgb& a, const Rgb& b) { return {a.r * b.r, a.g * b.g, a.b * b.b}; }
inline Rgb operator+(const Rgb& a, const Rgb& b) { return {a.r + b.r, a.g + b.g, a.b + b.b}; }
inline Rgb mix(const Rgb& a, const Rgb& b, double t) { return a * (1 - t) + b * t; }

// Per-frame random helpers.
struct Dice {
  nn::Rng rng;
  explicit Dice(uint64_t seed) : rng(seed) {}
  double uni(double a, double b) { return a + (b - a) * (rng.next_u32() * (1.0 / 4294967296.0)); }
  bool chance(double p) { return uni(0, 1) < p; }
  int below(int n) { return static_cast<int>(rng.below(static_cast<uint32_t>(n))); }
  double normal() { return rng.normal(); }
};

// ---------------------------------------------------------------------------------------------
// The scene: objects, the road-side profiles and the scene description.

enum class Shape : uint8_t { kBox, kCylinder, kSphere };
enum class Texture : uint8_t { kPlain, kFacade, kCarBody, kGlass, kFoliage, kBrick };

struct Object {
  Shape shape;
  SurfaceId id;
  Texture texture = Texture::kPlain;
  Vec3 c;          // box centre / cylinder axis base (x, y, z0) / sphere centre
  Vec3 half;       // box half extents; cylinder (radius, -, height); sphere (radius, -, -)
  double cos_yaw = 1, sin_yaw = 0;
  Rgb albedo;
  double intensity = 0.3;
  uint32_t salt = 0;
  Vec3 bound_c;    // bounding sphere for a quick reject
  double bound_r = 0;
};

struct Hit {
  double t = kInf;
  SurfaceId id = kSky;
  Vec3 normal{0, 0, 1};
  int object = -1;  // -1: ground
};

// One side of the road (left: s > 0, right: s < 0), as a profile over the distance e from the
// road edge.
struct Driveway {
  double x, half_len;  // centre and half length of the lowered kerb along the road
};
struct Side {
  bool curb = true;
  double curb_h = 0.12, curb_w = 0.2, walk_w = 2.5;
  double shoulder_w = 0.6;  // gravel when there is no curb
  double verge_amp = 0.04;  // grass unevenness (m)
  bool flush = false;       // no curb: shoulder and grass at road height (flush_verges)
  bool drop = false;        // embankment falling away beyond e_drop
  double e_drop = 4, drop_depth = 3, drop_w = 2;
  // A parking lane or bay at road height between the road edge and the curb/verge, for x in
  // [bay_x0, bay_x1] (parking_bays); `bay_marked`: white bay lines.
  bool bay = false, bay_marked = false;
  double bay_x0 = 0, bay_x1 = 0, bay_w = 2.2, bay_len = 5.5;
  std::vector<Driveway> driveways;  // lowered kerbs (driveways)
  double walk_end() const { return curb ? curb_w + walk_w : shoulder_w; }
};

// A repair patch of the road's asphalt, in road coordinates (x along, s lateral).
struct AsphaltPatch {
  double x0, x1, s0, s1;
  double tone;  // albedo factor
};

struct Marking {
  double s;          // lateral position of the line centre
  double width;
  double dash, gap;  // gap 0: solid
  double phase;
};

struct Scene {
  std::string category;
  SynthRealism realism;
  // Base plane: road.plane_z (from Tr_cam_to_road, tilted by slopes), plus slow undulation.
  double und_amp = 0, und_k = 0.1, und_phase = 0;
  SynthRoadGeometry road;
  double crown = 0.015;
  Side left, right;
  std::vector<Marking> markings;
  // The ego lane (um scenes): the road between the lateral positions s = ego_right and
  // s = ego_left, bounded by the inner edges of its lane markings (the centre line; the right
  // edge line when there is one) or the road edge. Set from the lane layout, so it is the same
  // whether the lane_markings element draws the lines or not.
  bool ego_lane = false;
  double ego_right = 0, ego_left = 0;
  bool bridge = false;
  double bridge_x0 = 0, bridge_x1 = 0, bridge_depth = 5;
  double hmin = -0.2, hmax = 0.4;  // bounds of the height field above the base plane
  std::vector<Object> objects;
  // Appearance.
  Rgb road_albedo, walk_albedo, curb_albedo, grass_albedo, gravel_albedo, low_albedo;
  Rgb parking_albedo, driveway_albedo;
  std::vector<AsphaltPatch> patches;
  // Wet patches: where value noise of cell `wet_cell` exceeds wet_threshold (wet_patches).
  bool wet = false;
  double wet_cell = 4, wet_threshold = 0.6;
  double noise_gain = 1;  // image noise factor (under-exposure amplifies it)
  bool walk_paving = true;
  double road_patchiness = 0.15;
  double road_intensity = 0.2, walk_intensity = 0.3;
  Vec3 sun{0, 0, 1};
  Rgb sun_rgb, ambient_rgb, sky_horizon, sky_zenith;
  double exposure = 1.0;
  uint32_t salt = 0;

  double centre(double x) const { return road.c0 + road.c1 * x + road.c2 * x * x; }
  double plane_z(double x, double y) const { return road.plane_z(x, y); }
  double undulation(double x) const { return und_amp * std::sin(und_k * x + und_phase); }
  // 0 dry .. 1 wet, on road-level asphalt (road, markings, parking).
  double wetness(double x, double y) const {
    if (!wet) return 0;
    return smoothstep(wet_threshold, wet_threshold + 0.06, value_noise(x, y, wet_cell, salt + 21));
  }
};

struct GroundSample {
  double h;  // above the base plane
  SurfaceId id;
};

// Scene layout (synth_scene.cpp).
// The height field: road, curbs, sidewalks, shoulders, grass, embankments and bridges.
GroundSample ground(const Scene& sc, double x, double y);
double ground_z(const Scene& sc, double x, double y);
Vec3 ground_normal(const Scene& sc, double x, double y);
// The whole scene of one frame, drawn from Dice(frame_seed) only.
Scene make_scene(const std::string& category, uint64_t frame_seed, const Calib& calib,
                 const SynthRealism& realism);

// Ray casting (synth_raycast.cpp).
bool hit_object(const Object& o, const Vec3& ro, const Vec3& rd, double tmax, double& t, Vec3& n);
// Nearest hit among the ground and the candidate objects (ascending indices, so a subset that
// holds every object the ray can hit gives exactly the result of testing them all).
Hit trace(const Scene& sc, const Vec3& ro, const Vec3& rd, double tmax, const int* candidates, size_t count);

// Objects binned by their bounding discs seen along the sun direction: a shadow ray from p can
// only hit objects whose disc covers p's cell.
struct SunGrid {
  Vec3 e1, e2;
  double a0 = 0, b0 = 0, cell = 1;
  int na = 0, nb = 0;
  std::vector<std::vector<int>> cells;

  SunGrid(const Scene& sc);
  const std::vector<int>* at(const Vec3& p) const;  // nullptr: no object can shadow p
};
bool in_shadow(const Scene& sc, const SunGrid& grid, const Vec3& p);

// Camera (synth_camera.cpp): fills fr.rgb, fr.surface, fr.depth and fr.shadow through
// fr.calib's P2; the sensor noise is drawn from its own stream of frame_seed.
void render_camera(const Scene& sc, const SynthOptions& opt, uint64_t frame_seed, SynthFrame& fr);
// fr.gt from fr.surface, with the invalid band of data/synth.h.
void label_ground_truth(int invalid_band_px, SynthFrame& fr);
// fr.lane_gt (um scenes; left empty otherwise) from fr.gt, fr.surface and fr.depth: the road
// pixels of fr.gt whose ground point lies in the scene's ego lane are lane, its other valid
// pixels not lane, its invalid ones invalid. No random draw.
void label_lane_ground_truth(const Scene& sc, SynthFrame& fr);

// LiDAR (synth_lidar.cpp): fills fr.cloud and fr.point_surface from the velodyne origin; the
// range, dropout and intensity noise are drawn from their own stream of frame_seed.
void scan_lidar(const Scene& sc, const SynthOptions& opt, uint64_t frame_seed, SynthFrame& fr);

}  // namespace roadfuse::data::synth_detail
