// Synthetic KITTI-format scenes: scene generation and ray casting (see data/synth.h).
#include "data/synth.h"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <stdexcept>

#include "nn/rng.h"

namespace roadfuse::data {

const char* surface_name(SurfaceId id) {
  static const char* names[kSurfaceCount] = {"sky",      "road",     "lane_marking", "curb",
                                             "sidewalk", "grass",    "gravel",       "low_ground",
                                             "car",      "building", "wall",         "pole",
                                             "trunk",    "foliage",  "railing"};
  return id < kSurfaceCount ? names[id] : "unknown";
}

bool SynthRoadGeometry::contains(double x, double y, double margin) const {
  if (x < x_begin || x > x_end) return false;
  return std::abs(y - (c0 + c1 * x + c2 * x * x)) <= half_width + margin;
}

Calib kitti_um000000_calib(int width, int height) {
  // training/calib/um_000000.txt of the KITTI road benchmark.
  auto m34 = [](std::initializer_list<double> v) {
    Matrix34d m;
    auto it = v.begin();
    for (int i = 0; i < 12; ++i) m(i / 4, i % 4) = *it++;
    return m;
  };
  Calib c;
  c.P0 = m34({7.215377e+02, 0, 6.095593e+02, 0, 0, 7.215377e+02, 1.728540e+02, 0, 0, 0, 1, 0});
  c.P1 = m34({7.215377e+02, 0, 6.095593e+02, -3.875744e+02, 0, 7.215377e+02, 1.728540e+02, 0, 0, 0, 1, 0});
  c.P2 = m34({7.215377e+02, 0, 6.095593e+02, 4.485728e+01, 0, 7.215377e+02, 1.728540e+02, 2.163791e-01, 0,
              0, 1, 2.745884e-03});
  c.P3 = m34({7.215377e+02, 0, 6.095593e+02, -3.395242e+02, 0, 7.215377e+02, 1.728540e+02, 2.199936e+00, 0,
              0, 1, 2.729905e-03});
  c.R0_rect << 9.999239e-01, 9.837760e-03, -7.445048e-03, -9.869795e-03, 9.999421e-01, -4.278459e-03,
      7.402527e-03, 4.351614e-03, 9.999631e-01;
  c.Tr_velo_to_cam = m34({7.533745e-03, -9.999714e-01, -6.166020e-04, -4.069766e-03, 1.480249e-02,
                          7.280733e-04, -9.998902e-01, -7.631618e-02, 9.998621e-01, 7.523790e-03,
                          1.480755e-02, -2.717806e-01});
  c.Tr_imu_to_velo = m34({9.999976e-01, 7.553071e-04, -2.035826e-03, -8.086759e-01, -7.854027e-04,
                          9.998898e-01, -1.482298e-02, 3.195559e-01, 2.024406e-03, 1.482454e-02,
                          9.998881e-01, -7.997231e-01});
  c.Tr_cam_to_road = m34({9.999570839814e-01, -5.508724949246e-03, -7.452906591504e-03, 9.610489538319e-03,
                          5.425697507328e-03, 9.999234779341e-01, -1.111504746388e-02, -1.597134401910e+00,
                          7.513565886504e-03, 1.107413060494e-02, 9.999104059534e-01, 2.788606298060e-01});
  const double sx = width / 1242.0, sy = height / 375.0;
  for (Matrix34d* p : {&c.P0, &c.P1, &c.P2, &c.P3}) {
    p->row(0) *= sx;
    p->row(1) *= sy;
  }
  return c;
}

std::vector<std::string> synthetic_frame_ids(int frames) {
  if (frames < 0) throw std::runtime_error("synth: frames: expected >= 0, got " + std::to_string(frames));
  // KITTI road training: 95 um, 96 umm, 98 uu.
  const int n_um = static_cast<int>(std::lround(frames * 95.0 / 289.0));
  const int n_umm = static_cast<int>(std::lround(frames * 96.0 / 289.0));
  std::vector<std::string> ids;
  ids.reserve(frames);
  char buf[32];
  for (int i = 0; i < frames; ++i) {
    const char* cat = i < n_um ? "um" : (i < n_um + n_umm ? "umm" : "uu");
    const int num = i < n_um ? i : (i < n_um + n_umm ? i - n_um : i - n_um - n_umm);
    std::snprintf(buf, sizeof buf, "%s_%06d", cat, num);
    ids.emplace_back(buf);
  }
  return ids;
}

namespace {

using Vec3 = Eigen::Vector3d;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kPi = std::numbers::pi;

uint64_t splitmix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

uint32_t hash3(int32_t a, int32_t b, uint32_t salt) {
  uint64_t h = splitmix64((static_cast<uint64_t>(static_cast<uint32_t>(a)) << 32) ^
                          static_cast<uint32_t>(b) ^ (static_cast<uint64_t>(salt) << 17));
  return static_cast<uint32_t>(h ^ (h >> 32));
}
double hash_unit(int32_t a, int32_t b, uint32_t salt) { return hash3(a, b, salt) * (1.0 / 4294967296.0); }

// Smooth value noise in [0, 1) with the given cell size (metres).
double value_noise(double x, double y, double cell, uint32_t salt) {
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

double smoothstep(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

struct Rgb {
  double r = 0, g = 0, b = 0;
};
Rgb operator*(const Rgb& a, double s) { return {a.r * s, a.g * s, a.b * s}; }
Rgb operator*(const Rgb& a, const Rgb& b) { return {a.r * b.r, a.g * b.g, a.b * b.b}; }
Rgb operator+(const Rgb& a, const Rgb& b) { return {a.r + b.r, a.g + b.g, a.b + b.b}; }
Rgb mix(const Rgb& a, const Rgb& b, double t) { return a * (1 - t) + b * t; }

// Per-frame random helpers.
struct Dice {
  nn::Rng rng;
  explicit Dice(uint64_t seed) : rng(seed) {}
  double uni(double a, double b) { return a + (b - a) * (rng.next_u32() * (1.0 / 4294967296.0)); }
  bool chance(double p) { return uni(0, 1) < p; }
  int below(int n) { return static_cast<int>(rng.below(static_cast<uint32_t>(n))); }
  double normal() { return rng.normal(); }
};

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

bool ray_box(const Object& o, const Vec3& ro, const Vec3& rd, double tmax, double& t_hit, Vec3& n) {
  const Vec3 q = ro - o.c;
  // Into the box frame (rotate by -yaw).
  const Vec3 lo(o.cos_yaw * q.x() + o.sin_yaw * q.y(), -o.sin_yaw * q.x() + o.cos_yaw * q.y(), q.z());
  const Vec3 ld(o.cos_yaw * rd.x() + o.sin_yaw * rd.y(), -o.sin_yaw * rd.x() + o.cos_yaw * rd.y(), rd.z());
  double t0 = 1e-6, t1 = tmax;
  int axis = -1;
  double sign = 0;
  for (int a = 0; a < 3; ++a) {
    if (std::abs(ld[a]) < 1e-12) {
      if (std::abs(lo[a]) > o.half[a]) return false;
      continue;
    }
    const double inv = 1.0 / ld[a];
    double ta = (-o.half[a] - lo[a]) * inv, tb = (o.half[a] - lo[a]) * inv;
    double s = -1;
    if (ta > tb) {
      std::swap(ta, tb);
      s = 1;
    }
    if (ta > t0) {
      t0 = ta;
      axis = a;
      sign = s;
    }
    t1 = std::min(t1, tb);
    if (t0 > t1) return false;
  }
  if (axis < 0) return false;  // origin inside the box
  t_hit = t0;
  Vec3 ln = Vec3::Zero();
  ln[axis] = sign;
  n = Vec3(o.cos_yaw * ln.x() - o.sin_yaw * ln.y(), o.sin_yaw * ln.x() + o.cos_yaw * ln.y(), ln.z());
  return true;
}

bool ray_cylinder(const Object& o, const Vec3& ro, const Vec3& rd, double tmax, double& t_hit, Vec3& n) {
  const double r = o.half.x(), z0 = o.c.z(), z1 = o.c.z() + o.half.z();
  const double px = ro.x() - o.c.x(), py = ro.y() - o.c.y();
  const double a = rd.x() * rd.x() + rd.y() * rd.y();
  double best = kInf;
  if (a > 1e-12) {
    const double b = px * rd.x() + py * rd.y();
    const double c = px * px + py * py - r * r;
    const double disc = b * b - a * c;
    if (disc >= 0) {
      const double t = (-b - std::sqrt(disc)) / a;
      const double z = ro.z() + t * rd.z();
      if (t > 1e-6 && t < tmax && z >= z0 && z <= z1) {
        best = t;
        n = Vec3(px + t * rd.x(), py + t * rd.y(), 0) / r;
      }
    }
  }
  if (std::abs(rd.z()) > 1e-12) {  // top cap
    const double t = (z1 - ro.z()) / rd.z();
    if (t > 1e-6 && t < std::min(best, tmax)) {
      const double x = px + t * rd.x(), y = py + t * rd.y();
      if (x * x + y * y <= r * r) {
        best = t;
        n = Vec3(0, 0, 1);
      }
    }
  }
  if (best == kInf) return false;
  t_hit = best;
  return true;
}

bool ray_sphere(const Object& o, const Vec3& ro, const Vec3& rd, double tmax, double& t_hit, Vec3& n) {
  const Vec3 oc = ro - o.c;
  const double b = oc.dot(rd), c = oc.squaredNorm() - o.half.x() * o.half.x();
  const double disc = b * b - c;
  if (disc < 0) return false;
  const double t = -b - std::sqrt(disc);
  if (t <= 1e-6 || t >= tmax) return false;
  t_hit = t;
  n = (oc + t * rd) / o.half.x();
  return true;
}

// One side of the road (left: s > 0, right: s < 0), as a profile over the distance e from the
// road edge.
struct Side {
  bool curb = true;
  double curb_h = 0.12, curb_w = 0.2, walk_w = 2.5;
  double shoulder_w = 0.6;  // gravel when there is no curb
  double verge_amp = 0.04;  // grass unevenness (m)
  bool drop = false;        // embankment falling away beyond e_drop
  double e_drop = 4, drop_depth = 3, drop_w = 2;
  double walk_end() const { return curb ? curb_w + walk_w : shoulder_w; }
};

struct Marking {
  double s;          // lateral position of the line centre
  double width;
  double dash, gap;  // gap 0: solid
  double phase;
};

struct Scene {
  std::string category;
  // Base plane z = pz0 + pzx x + pzy y (from Tr_cam_to_road), plus slow undulation.
  double pz0 = -1.7, pzx = 0, pzy = 0;
  double und_amp = 0, und_k = 0.1, und_phase = 0;
  SynthRoadGeometry road;
  double crown = 0.015;
  Side left, right;
  std::vector<Marking> markings;
  bool bridge = false;
  double bridge_x0 = 0, bridge_x1 = 0, bridge_depth = 5;
  double hmin = -0.2, hmax = 0.4;  // bounds of the height field above the base plane
  std::vector<Object> objects;
  // Appearance.
  Rgb road_albedo, walk_albedo, curb_albedo, grass_albedo, gravel_albedo, low_albedo;
  bool walk_paving = true;
  double road_patchiness = 0.15;
  double road_intensity = 0.2, walk_intensity = 0.3;
  Vec3 sun{0, 0, 1};
  Rgb sun_rgb, ambient_rgb, sky_horizon, sky_zenith;
  double exposure = 1.0;
  uint32_t salt = 0;

  double centre(double x) const { return road.c0 + road.c1 * x + road.c2 * x * x; }
  double plane_z(double x, double y) const { return pz0 + pzx * x + pzy * y; }
  double undulation(double x) const { return und_amp * std::sin(und_k * x + und_phase); }
};

struct GroundSample {
  double h;  // above the base plane
  SurfaceId id;
};

// The height field: road, curbs, sidewalks, shoulders, grass, embankments and bridges.
GroundSample ground(const Scene& sc, double x, double y) {
  const double s = y - sc.centre(x);
  const double hw = sc.road.half_width;
  const double e = std::abs(s) - hw;
  const double base = sc.undulation(x);
  if (e <= 0) {
    const double q = s / hw;
    GroundSample g{base - sc.crown * q * q, kRoad};
    for (const Marking& m : sc.markings) {
      if (std::abs(s - m.s) > m.width * 0.5) continue;
      if (m.gap > 0 && std::fmod(x + m.phase + 1000.0, m.dash + m.gap) > m.dash) continue;
      g.id = kLaneMarking;
      break;
    }
    return g;
  }
  const Side& side = s > 0 ? sc.left : sc.right;
  const double edge = base - sc.crown;
  GroundSample g{edge, kGravel};
  if (side.curb) {
    g.h = edge + side.curb_h * smoothstep(0.0, 0.02, e);
    if (e < side.curb_w) {
      g.id = kCurb;
    } else if (e < side.curb_w + side.walk_w) {
      g.id = kSidewalk;
    } else {
      const double n = value_noise(x, y, 2.5, sc.salt + 11) + 0.5 * value_noise(x, y, 0.7, sc.salt + 12);
      g.h = edge + side.curb_h - 0.04 + side.verge_amp * n;
      g.id = kGrass;
    }
  } else {
    const double n = value_noise(x, y, 0.3, sc.salt + 13);
    if (e < side.shoulder_w) {
      g.h = edge - 0.03 * smoothstep(0.0, 0.2, e) + 0.01 * n;
    } else {
      const double v = value_noise(x, y, 2.5, sc.salt + 11) + 0.5 * value_noise(x, y, 0.7, sc.salt + 12);
      g.h = edge - 0.03 + side.verge_amp * v * smoothstep(side.shoulder_w, side.shoulder_w + 1.0, e);
      g.id = kGrass;
    }
  }
  if (side.drop && e > side.e_drop) {
    const double d = side.drop_depth * smoothstep(side.e_drop, side.e_drop + side.drop_w, e);
    g.h -= d;
    if (d > 0.3) g.id = kLowGround;
  }
  if (sc.bridge) {
    const double deck = side.walk_end() + 0.25;
    const double along = smoothstep(sc.bridge_x0, sc.bridge_x0 + 0.05, x) *
                         (1 - smoothstep(sc.bridge_x1 - 0.05, sc.bridge_x1, x));
    const double d = sc.bridge_depth * smoothstep(deck, deck + 0.03, e) * along;
    if (d > 0) {
      g.h -= d;
      if (d > 0.3) g.id = kLowGround;
    }
  }
  return g;
}

double ground_z(const Scene& sc, double x, double y) { return sc.plane_z(x, y) + ground(sc, x, y).h; }

Vec3 ground_normal(const Scene& sc, double x, double y) {
  const double eps = 0.01;
  const double dzx = (ground_z(sc, x + eps, y) - ground_z(sc, x - eps, y)) / (2 * eps);
  const double dzy = (ground_z(sc, x, y + eps) - ground_z(sc, x, y - eps)) / (2 * eps);
  return Vec3(-dzx, -dzy, 1).normalized();
}

// Ray march through the slab [hmin, hmax] above the base plane, then bisect the crossing.
bool trace_ground(const Scene& sc, const Vec3& ro, const Vec3& rd, double tmax, double& t_hit) {
  const double g0 = ro.z() - sc.plane_z(ro.x(), ro.y());
  const double g1 = rd.z() - sc.pzx * rd.x() - sc.pzy * rd.y();
  if (g1 >= -1e-9) return false;
  const double t_in = std::max(0.0, (sc.hmax - g0) / g1);
  const double t_out = std::min(tmax, (sc.hmin - g0) / g1);
  if (t_in >= t_out) return false;
  auto f = [&](double t) {
    const double x = ro.x() + t * rd.x(), y = ro.y() + t * rd.y();
    return g0 + g1 * t - ground(sc, x, y).h;
  };
  double t_prev = t_in;
  double t = t_in;
  while (t < t_out) {
    const double step = std::max(0.02, 0.008 * t);
    t = std::min(t + step, t_out);
    if (f(t) < 0) {
      double lo = t_prev, hi = t;
      for (int k = 0; k < 14; ++k) {
        const double mid = 0.5 * (lo + hi);
        (f(mid) < 0 ? hi : lo) = mid;
      }
      t_hit = hi;
      return true;
    }
    t_prev = t;
  }
  return false;
}

bool hit_object(const Object& o, const Vec3& ro, const Vec3& rd, double tmax, double& t, Vec3& n) {
  const Vec3 oc = o.bound_c - ro;
  const double tca = oc.dot(rd);
  if (tca + o.bound_r < 0 || tca - o.bound_r > tmax) return false;
  if (oc.squaredNorm() - tca * tca > o.bound_r * o.bound_r) return false;
  switch (o.shape) {
    case Shape::kBox: return ray_box(o, ro, rd, tmax, t, n);
    case Shape::kCylinder: return ray_cylinder(o, ro, rd, tmax, t, n);
    case Shape::kSphere: return ray_sphere(o, ro, rd, tmax, t, n);
  }
  return false;
}

// Nearest hit among the ground and the candidate objects (ascending indices, so a subset that
// holds every object the ray can hit gives exactly the result of testing them all).
Hit trace(const Scene& sc, const Vec3& ro, const Vec3& rd, double tmax, const int* candidates, size_t count) {
  Hit hit;
  double t;
  Vec3 n;
  for (size_t k = 0; k < count; ++k) {
    const int i = candidates[k];
    if (hit_object(sc.objects[i], ro, rd, std::min(hit.t, tmax), t, n)) {
      hit.t = t;
      hit.normal = n;
      hit.id = sc.objects[i].id;
      hit.object = i;
    }
  }
  if (trace_ground(sc, ro, rd, std::min(hit.t, tmax), t)) {
    hit.t = t;
    hit.object = -1;
    const Vec3 p = ro + t * rd;
    hit.id = ground(sc, p.x(), p.y()).id;
    hit.normal = ground_normal(sc, p.x(), p.y());
  }
  return hit;
}

// Objects binned by their bounding discs seen along the sun direction: a shadow ray from p can
// only hit objects whose disc covers p's cell.
struct SunGrid {
  Vec3 e1, e2;
  double a0 = 0, b0 = 0, cell = 1;
  int na = 0, nb = 0;
  std::vector<std::vector<int>> cells;

  SunGrid(const Scene& sc) {
    const Vec3 helper = std::abs(sc.sun.z()) < 0.9 ? Vec3(0, 0, 1) : Vec3(1, 0, 0);
    e1 = sc.sun.cross(helper).normalized();
    e2 = sc.sun.cross(e1);
    if (sc.objects.empty()) return;
    double a1 = -kInf, b1 = -kInf;
    a0 = b0 = kInf;
    for (const Object& o : sc.objects) {
      const double a = o.bound_c.dot(e1), b = o.bound_c.dot(e2);
      a0 = std::min(a0, a - o.bound_r);
      b0 = std::min(b0, b - o.bound_r);
      a1 = std::max(a1, a + o.bound_r);
      b1 = std::max(b1, b + o.bound_r);
    }
    cell = std::max({0.5, (a1 - a0) / 256, (b1 - b0) / 256});
    na = static_cast<int>((a1 - a0) / cell) + 1;
    nb = static_cast<int>((b1 - b0) / cell) + 1;
    cells.resize(static_cast<size_t>(na) * nb);
    for (size_t i = 0; i < sc.objects.size(); ++i) {
      const Object& o = sc.objects[i];
      const double a = o.bound_c.dot(e1) - a0, b = o.bound_c.dot(e2) - b0;
      const int ia0 = std::max(0, static_cast<int>((a - o.bound_r) / cell));
      const int ia1 = std::min(na - 1, static_cast<int>((a + o.bound_r) / cell));
      const int ib0 = std::max(0, static_cast<int>((b - o.bound_r) / cell));
      const int ib1 = std::min(nb - 1, static_cast<int>((b + o.bound_r) / cell));
      for (int ia = ia0; ia <= ia1; ++ia)
        for (int ib = ib0; ib <= ib1; ++ib) cells[static_cast<size_t>(ia) * nb + ib].push_back(static_cast<int>(i));
    }
  }

  const std::vector<int>* at(const Vec3& p) const {
    if (cells.empty()) return nullptr;
    const double a = (p.dot(e1) - a0) / cell, b = (p.dot(e2) - b0) / cell;
    if (a < 0 || b < 0 || a >= na || b >= nb) return nullptr;
    return &cells[static_cast<size_t>(a) * nb + static_cast<size_t>(b)];
  }
};

bool in_shadow(const Scene& sc, const SunGrid& grid, const Vec3& p) {
  const std::vector<int>* cell = grid.at(p);
  if (!cell) return false;
  double t;
  Vec3 n;
  for (int i : *cell)
    if (hit_object(sc.objects[i], p, sc.sun, 300.0, t, n)) return true;
  return false;
}

// ---------------------------------------------------------------------------------------------
// Scene generation.

Object make_box(SurfaceId id, Vec3 centre, Vec3 half, double yaw, Rgb albedo, double intensity,
                Texture tex, uint32_t salt) {
  Object o{Shape::kBox, id, tex, centre, half, std::cos(yaw), std::sin(yaw), albedo, intensity, salt,
           centre, half.norm()};
  return o;
}
Object make_cylinder(SurfaceId id, double x, double y, double z0, double radius, double height,
                     Rgb albedo, double intensity) {
  Object o{Shape::kCylinder, id, Texture::kPlain, Vec3(x, y, z0), Vec3(radius, 0, height), 1, 0,
           albedo, intensity, 0, Vec3(x, y, z0 + height / 2), std::hypot(radius, height / 2)};
  return o;
}
Object make_sphere(SurfaceId id, Vec3 c, double radius, Rgb albedo, double intensity, uint32_t salt) {
  Object o{Shape::kSphere, id, Texture::kFoliage, c, Vec3(radius, 0, 0), 1, 0, albedo, intensity, salt,
           c, radius};
  return o;
}

Rgb jitter(Dice& dice, Rgb c, double amount) {
  const double k = dice.uni(1 - amount, 1 + amount);
  return {c.r * k * dice.uni(0.95, 1.05), c.g * k * dice.uni(0.95, 1.05), c.b * k * dice.uni(0.95, 1.05)};
}

// A point beside the road at longitudinal x, lateral distance e beyond the edge of `side_sign`.
Vec3 beside_road(const Scene& sc, double x, int side_sign, double e) {
  const double y = sc.centre(x) + side_sign * (sc.road.half_width + e);
  return Vec3(x, y, ground_z(sc, x, y));
}
double road_yaw(const Scene& sc, double x) { return std::atan(sc.road.c1 + 2 * sc.road.c2 * x); }

void add_car(Scene& sc, Dice& dice, double x, double s) {
  const double y = sc.centre(x) + s;
  const double z = ground_z(sc, x, y);
  const double yaw = road_yaw(sc, x) + dice.uni(-0.05, 0.05);
  const double len = dice.uni(3.8, 4.8), wid = dice.uni(1.65, 1.9);
  static const Rgb paints[] = {{0.6, 0.6, 0.62}, {0.05, 0.05, 0.06}, {0.55, 0.05, 0.04},
                               {0.1, 0.15, 0.4}, {0.7, 0.7, 0.7},    {0.3, 0.3, 0.32},
                               {0.45, 0.4, 0.3}, {0.8, 0.8, 0.78}};
  const Rgb paint = jitter(dice, paints[dice.below(8)], 0.1);
  const double intensity = dice.uni(0.1, 0.5);
  const uint32_t salt = static_cast<uint32_t>(dice.rng.next_u32());
  const double body_h = dice.uni(0.75, 0.95);
  sc.objects.push_back(make_box(kCar, Vec3(x, y, z + 0.15 + body_h / 2), Vec3(len / 2, wid / 2, body_h / 2),
                                yaw, paint, intensity, Texture::kCarBody, salt));
  const double cabin_h = dice.uni(0.45, 0.6);
  sc.objects.push_back(make_box(kCar, Vec3(x - 0.2 * std::cos(yaw), y - 0.2 * std::sin(yaw),
                                           z + 0.15 + body_h + cabin_h / 2),
                                Vec3(len * 0.27, wid * 0.44, cabin_h / 2), yaw, paint, intensity * 0.6,
                                Texture::kGlass, salt));
}

Side random_side(Dice& dice, const std::string& cat) {
  Side side;
  side.curb = dice.chance(cat == "uu" ? 0.35 : 0.92);
  side.curb_h = dice.uni(0.10, 0.15);
  side.curb_w = dice.uni(0.15, 0.25);
  side.walk_w = dice.uni(1.5, 4.0);
  side.shoulder_w = dice.uni(0.3, 1.5);
  side.verge_amp = dice.uni(0.02, 0.10);
  return side;
}

Scene make_scene(const std::string& category, uint64_t frame_seed, const Calib& calib) {
  Dice dice(frame_seed);
  Scene sc;
  sc.category = category;
  sc.salt = static_cast<uint32_t>(dice.rng.next_u32());

  // Base plane from Tr_cam_to_road: the road frame's y (down) is 0 on the road.
  {
    // Tr_cam_to_road maps rectified camera coordinates, so the chain includes R0_rect.
    const Eigen::RowVector4d road_y = calib.Tr_cam_to_road->row(1);
    const Eigen::RowVector4d plane = road_y * calib.velo_to_rect_cam();  // 0 on the road
    sc.pz0 = -plane(3) / plane(2);
    sc.pzx = -plane(0) / plane(2);
    sc.pzy = -plane(1) / plane(2);
  }
  sc.und_amp = dice.chance(0.5) ? dice.uni(0.0, 0.12) : 0.0;
  sc.und_k = 2 * kPi / dice.uni(40, 120);
  // Zero at x = 0: the ground under the car stays on the calibrated road plane.
  sc.und_phase = dice.chance(0.5) ? 0.0 : kPi;

  // Road footprint and markings by category.
  double width;
  if (category == "umm") width = dice.uni(9.0, 12.5);
  else if (category == "um") width = dice.uni(6.0, 9.0);
  else width = dice.uni(5.0, 7.0);
  sc.road.half_width = width / 2;
  sc.road.c1 = dice.chance(0.3) ? 0.0 : dice.uni(-0.06, 0.06);
  sc.road.c2 = dice.chance(0.35) ? 0.0 : dice.uni(-0.004, 0.004);
  sc.road.x_begin = -20;
  sc.road.x_end = 300;
  sc.crown = dice.uni(0.0, 0.03);
  const double dash = dice.uni(2.5, 4.5), gap = dash * dice.uni(1.5, 2.5), line_w = dice.uni(0.1, 0.16);
  if (category == "um") {
    // Two lanes, the car in the right one.
    sc.road.c0 = width / 4 + dice.uni(-0.4, 0.4);
    sc.markings.push_back({0.0, line_w, dash, gap, dice.uni(0, 10)});
    if (dice.chance(0.6)) {
      sc.markings.push_back({sc.road.half_width - 0.3, line_w, 0, 0, 0});
      sc.markings.push_back({-sc.road.half_width + 0.3, line_w, 0, 0, 0});
    }
  } else if (category == "umm") {
    const int lanes = width > 10.5 ? 4 : 3;
    const double lane_w = width / lanes;
    const int ego_lane = dice.below(lanes);  // 0 = rightmost
    sc.road.c0 = sc.road.half_width - (ego_lane + 0.5) * lane_w + dice.uni(-0.3, 0.3);
    for (int k = 1; k < lanes; ++k) {
      const double s = -sc.road.half_width + k * lane_w;
      const bool centre_solid = lanes == 4 && k == 2 && dice.chance(0.5);
      sc.markings.push_back({s, line_w, centre_solid ? 0 : dash, centre_solid ? 0 : gap, dice.uni(0, 10)});
    }
    sc.markings.push_back({sc.road.half_width - 0.25, line_w, 0, 0, 0});
    sc.markings.push_back({-sc.road.half_width + 0.25, line_w, 0, 0, 0});
  } else {
    sc.road.c0 = dice.uni(-0.2, 0.8);
  }
  sc.left = random_side(dice, category);
  sc.right = random_side(dice, category);

  // The ALT outlier cases: an embankment beside the road, or the road on a bridge.
  const double outlier = dice.uni(0, 1);
  if (outlier < 0.15) {
    Side& side = dice.chance(0.5) ? sc.left : sc.right;
    side.drop = true;
    side.e_drop = side.walk_end() + dice.uni(0.3, 3.0);
    side.drop_depth = dice.uni(1.5, 5.0);
    side.drop_w = dice.uni(1.0, 4.0);
  } else if (outlier < 0.27) {
    sc.bridge = true;
    sc.bridge_x0 = dice.uni(-5, 25);
    sc.bridge_x1 = sc.bridge_x0 + dice.uni(20, 60);
    sc.bridge_depth = dice.uni(3.0, 7.0);
  }
  double max_drop = 0;
  for (const Side* s : {&sc.left, &sc.right})
    if (s->drop) max_drop = std::max(max_drop, s->drop_depth);
  if (sc.bridge) max_drop = std::max(max_drop, sc.bridge_depth);
  sc.hmin = -std::abs(sc.und_amp) - sc.crown - 0.06 - max_drop;
  sc.hmax = std::abs(sc.und_amp) + 0.15 + 0.12 + 0.05;

  // Appearance. Sidewalks look like the road in some frames (the RGB-only hard case).
  const double grey = dice.uni(0.09, 0.22);
  sc.road_albedo = jitter(dice, {grey, grey, grey * dice.uni(0.98, 1.08)}, 0.03);
  sc.road_patchiness = dice.uni(0.05, 0.25);
  sc.walk_paving = !dice.chance(0.3);
  if (sc.walk_paving) {
    static const Rgb pavings[] = {{0.38, 0.37, 0.36}, {0.42, 0.30, 0.26}, {0.30, 0.30, 0.31}, {0.48, 0.46, 0.42}};
    sc.walk_albedo = jitter(dice, pavings[dice.below(4)], 0.12);
  } else {
    const double k = dice.uni(1.0, 1.35);
    sc.walk_albedo = sc.road_albedo * k;
  }
  sc.curb_albedo = jitter(dice, {0.40, 0.40, 0.39}, 0.15);
  sc.grass_albedo = dice.chance(0.2) ? jitter(dice, {0.22, 0.20, 0.10}, 0.15) : jitter(dice, {0.10, 0.20, 0.06}, 0.2);
  sc.gravel_albedo = jitter(dice, {0.28, 0.25, 0.21}, 0.15);
  sc.low_albedo = jitter(dice, {0.16, 0.18, 0.10}, 0.2);
  sc.road_intensity = dice.uni(0.10, 0.30);
  sc.walk_intensity = dice.uni(0.22, 0.40);

  const bool overcast = dice.chance(0.12);
  // Mostly from the side, so that buildings, trees and poles cast shadows across the road.
  const double sun_el = dice.uni(12, 50) * kPi / 180;
  const double sun_az = dice.chance(0.75) ? (dice.chance(0.5) ? 1 : -1) * dice.uni(35, 145) * kPi / 180
                                          : dice.uni(0, 2 * kPi);
  sc.sun = Vec3(std::cos(sun_el) * std::cos(sun_az), std::cos(sun_el) * std::sin(sun_az), std::sin(sun_el));
  const double sun_k = overcast ? 0.15 : dice.uni(0.8, 1.3);
  sc.sun_rgb = Rgb{1.0, dice.uni(0.93, 1.0), dice.uni(0.82, 0.95)} * (sun_k * 2.2);
  const double amb = overcast ? dice.uni(0.9, 1.2) : dice.uni(0.35, 0.7);
  sc.ambient_rgb = Rgb{dice.uni(0.85, 0.95), dice.uni(0.9, 1.0), 1.05} * amb;
  sc.sky_zenith = overcast ? Rgb{0.75, 0.77, 0.8} : jitter(dice, {0.35, 0.55, 0.95}, 0.15);
  sc.sky_horizon = overcast ? Rgb{0.9, 0.9, 0.92} : jitter(dice, {0.85, 0.88, 0.95}, 0.05);
  sc.exposure = dice.uni(0.75, 1.25);

  // Objects beside the road.
  const double x_far = 90;
  auto blocked = [&](double x) { return sc.bridge && x > sc.bridge_x0 - 4 && x < sc.bridge_x1 + 4; };
  for (int side_sign : {1, -1}) {
    const Side& side = side_sign > 0 ? sc.left : sc.right;
    const double free_e = side.drop ? side.e_drop - 0.5 : 1e9;
    const double row_e = side.walk_end() + (side.curb ? dice.uni(0.0, 3.0) : dice.uni(1.5, 5.0));
    // Buildings, with gaps.
    const double p_building = category == "uu" ? 0.3 : 0.65;
    if (dice.chance(p_building) && row_e + 2 < free_e) {
      static const Rgb facades[] = {{0.55, 0.52, 0.45}, {0.65, 0.62, 0.58}, {0.50, 0.35, 0.28},
                                    {0.7, 0.68, 0.6},   {0.4, 0.42, 0.45},  {0.6, 0.55, 0.4}};
      double x = dice.uni(-12, 8);
      while (x < x_far + 30) {
        const double len = dice.uni(8, 25);
        const double xc = x + len / 2;
        if (!blocked(xc)) {
          const double depth = dice.uni(8, 14), height = dice.uni(5, 20);
          const Vec3 front = beside_road(sc, xc, side_sign, row_e);
          const double yaw = road_yaw(sc, xc);
          const Vec3 c = front + Vec3(-std::sin(yaw), std::cos(yaw), 0) * (side_sign * depth / 2) +
                         Vec3(0, 0, height / 2 - 0.3);
          sc.objects.push_back(make_box(kBuilding, c, Vec3(len / 2, depth / 2, height / 2), yaw,
                                        jitter(dice, facades[dice.below(6)], 0.1), dice.uni(0.2, 0.35),
                                        Texture::kFacade, static_cast<uint32_t>(dice.rng.next_u32())));
        }
        x += len + (dice.chance(0.4) ? dice.uni(2, 15) : 0.0);
      }
    } else if (dice.chance(0.35) && row_e + 0.5 < free_e) {
      // A wall or hedge along the sidewalk.
      const bool hedge = dice.chance(0.4);
      const Rgb albedo = hedge ? jitter(dice, {0.08, 0.16, 0.05}, 0.2)
                               : jitter(dice, dice.chance(0.5) ? Rgb{0.45, 0.25, 0.2} : Rgb{0.5, 0.5, 0.48}, 0.1);
      const double height = dice.uni(1.0, 2.6), thick = dice.uni(0.3, 0.8);
      const uint32_t salt = static_cast<uint32_t>(dice.rng.next_u32());
      for (double x = dice.uni(-10, 10); x < x_far; x += 6) {
        if (blocked(x + 3)) continue;
        const Vec3 c = beside_road(sc, x + 3, side_sign, row_e + thick / 2) + Vec3(0, 0, height / 2 - 0.2);
        sc.objects.push_back(make_box(kWall, c, Vec3(3.05, thick / 2, height / 2), road_yaw(sc, x + 3), albedo,
                                      hedge ? 0.45 : 0.3, hedge ? Texture::kFoliage : Texture::kBrick, salt));
      }
    }
    // Trees on the verge.
    if (dice.chance(category == "uu" ? 0.7 : 0.5)) {
      const double tree_e = side.walk_end() + dice.uni(0.5, 2.0);
      if (tree_e + 1 < free_e) {
        for (double x = dice.uni(-5, 10); x < x_far; x += dice.uni(7, 20)) {
          if (blocked(x)) continue;
          const Vec3 base = beside_road(sc, x, side_sign, tree_e + dice.uni(0, 1.5));
          const double trunk_h = dice.uni(2.0, 4.0), crown_r = dice.uni(1.5, 3.5);
          sc.objects.push_back(make_cylinder(kTrunk, base.x(), base.y(), base.z() - 0.2, dice.uni(0.12, 0.3),
                                             trunk_h + crown_r * 0.5, jitter(dice, {0.22, 0.16, 0.1}, 0.15), 0.25));
          sc.objects.push_back(make_sphere(kFoliage, base + Vec3(0, 0, trunk_h + crown_r * 0.8), crown_r,
                                           jitter(dice, {0.09, 0.17, 0.05}, 0.25), dice.uni(0.35, 0.5),
                                           static_cast<uint32_t>(dice.rng.next_u32())));
        }
      }
    }
    // Poles (street lights, tram masts): thin hard shadows across the road.
    if (dice.chance(0.7)) {
      const double pole_e = side.curb ? side.curb_w + 0.3 : side.shoulder_w + 0.3;
      for (double x = dice.uni(0, 15); x < x_far; x += dice.uni(15, 35)) {
        const Vec3 base = beside_road(sc, x, side_sign, pole_e);
        sc.objects.push_back(make_cylinder(kPole, base.x(), base.y(), base.z() - 0.2, dice.uni(0.06, 0.13),
                                           dice.uni(5, 9), jitter(dice, {0.45, 0.45, 0.47}, 0.15), 0.4));
      }
    }
    // Bridge parapets.
    if (sc.bridge) {
      const double e = side.walk_end() + 0.05;
      for (double x = sc.bridge_x0; x < sc.bridge_x1; x += 2) {
        const double xc = std::min(x + 1, sc.bridge_x1 - 0.05);
        const Vec3 c = beside_road(sc, xc, side_sign, e + 0.1);
        sc.objects.push_back(make_box(kRailing, c + Vec3(0, 0, 0.45), Vec3(1.02, 0.1, 0.5), road_yaw(sc, xc),
                                      jitter(dice, {0.55, 0.55, 0.52}, 0.1), 0.35, Texture::kPlain, 0));
      }
    }
  }
  // Cars: parked at the road edges and driving in the lanes.
  const int parked = dice.below(category == "uu" ? 4 : 6);
  for (int k = 0; k < parked; ++k) {
    const int sign = dice.chance(0.6) ? -1 : 1;
    add_car(sc, dice, dice.uni(6, 70), sign * (sc.road.half_width - dice.uni(0.9, 1.2)));
  }
  const int moving = dice.below(4);
  for (int k = 0; k < moving; ++k) {
    const double s = dice.uni(-sc.road.half_width + 1.2, sc.road.half_width - 1.2);
    add_car(sc, dice, dice.uni(10, 80), s);
  }
  return sc;
}

// ---------------------------------------------------------------------------------------------
// Shading.

Rgb surface_albedo(const Scene& sc, const Hit& hit, const Vec3& p) {
  const double x = p.x(), y = p.y();
  const uint32_t salt = sc.salt;
  if (hit.object < 0) {
    const double fine = value_noise(x, y, 0.05, salt + 1) - 0.5;
    const double blotch = value_noise(x, y, 1.7, salt + 2) - 0.5;
    switch (hit.id) {
      case kRoad: {
        const double patch = value_noise(x, y, 6.0, salt + 3) > 0.72 ? -0.25 : 0.0;
        return sc.road_albedo * (1 + 0.25 * fine + sc.road_patchiness * 2 * blotch + patch * sc.road_patchiness * 3);
      }
      case kLaneMarking: return Rgb{0.75, 0.75, 0.72} * (0.8 + 0.3 * value_noise(x, y, 0.4, salt + 4));
      case kCurb: return sc.curb_albedo * (1 + 0.2 * fine);
      case kSidewalk: {
        if (!sc.walk_paving) return sc.walk_albedo * (1 + 0.25 * fine + 0.3 * blotch);
        const double s = y - sc.centre(x);
        const bool joint = std::fmod(std::abs(x) + 100, 0.4) < 0.03 || std::fmod(std::abs(s) + 100, 0.3) < 0.03;
        return sc.walk_albedo * ((joint ? 0.7 : 1.0) * (1 + 0.15 * fine + 0.2 * blotch));
      }
      case kGrass: return sc.grass_albedo * (1 + 0.6 * fine + 0.5 * blotch);
      case kGravel: return sc.gravel_albedo * (1 + 0.5 * fine + 0.2 * blotch);
      default: return sc.low_albedo * (1 + 0.5 * fine + 0.4 * blotch);
    }
  }
  const Object& o = sc.objects[hit.object];
  switch (o.texture) {
    case Texture::kFacade: {
      const Vec3 q = p - o.c;
      const double along = o.cos_yaw * q.x() + o.sin_yaw * q.y() + o.half.x();
      const double across = -o.sin_yaw * q.x() + o.cos_yaw * q.y() + o.half.y();
      const double u = std::abs(hit.normal.dot(Vec3(o.cos_yaw, o.sin_yaw, 0))) > 0.7 ? across : along;
      const double h = q.z() + o.half.z();
      const bool window = h > 1.2 && h < 2 * o.half.z() - 0.8 && std::fmod(u + 0.3, 3.0) > 1.0 &&
                          std::fmod(h, 3.0) > 1.0 && std::fmod(h, 3.0) < 2.3 && std::abs(hit.normal.z()) < 0.5;
      if (window) return Rgb{0.05, 0.06, 0.08} * (0.6 + hash_unit(static_cast<int>(u / 3), static_cast<int>(h / 3), o.salt));
      return o.albedo * (1 + 0.15 * (value_noise(u, h, 0.3, o.salt) - 0.5));
    }
    case Texture::kGlass: {
      const bool pillar = std::abs(hit.normal.z()) > 0.5;
      return pillar ? o.albedo : Rgb{0.04, 0.05, 0.06};
    }
    case Texture::kCarBody: {
      const double h = p.z() - (o.c.z() - o.half.z());
      return h < 0.18 ? Rgb{0.03, 0.03, 0.03} : o.albedo;
    }
    case Texture::kFoliage: {
      const double n = value_noise(x + p.z() * 1.3, y - p.z() * 0.7, 0.25, o.salt) - 0.5;
      return o.albedo * (1 + 0.9 * n);
    }
    case Texture::kBrick: {
      const Vec3 q = p - o.c;
      const double along = o.cos_yaw * q.x() + o.sin_yaw * q.y();
      const bool mortar = std::fmod(q.z() + 10, 0.25) < 0.03 || std::fmod(along + 100 + 0.12 * std::floor((q.z() + 10) / 0.25), 0.5) < 0.03;
      return o.albedo * (mortar ? 1.3 : 1.0);
    }
    case Texture::kPlain: break;
  }
  return o.albedo;
}

double surface_intensity(const Scene& sc, const Hit& hit, const Vec3& p) {
  if (hit.object >= 0) return sc.objects[hit.object].intensity;
  switch (hit.id) {
    case kRoad: return sc.road_intensity * (0.85 + 0.3 * value_noise(p.x(), p.y(), 0.5, sc.salt + 5));
    case kLaneMarking: return 0.75;
    case kCurb: return 0.35;
    case kSidewalk: return sc.walk_intensity;
    case kGrass: return 0.45;
    case kGravel: return 0.3;
    default: return 0.38;
  }
}

Rgb sky_colour(const Scene& sc, const Vec3& rd) {
  const double up = std::clamp(rd.z() * 4.0, 0.0, 1.0);
  Rgb c = mix(sc.sky_horizon, sc.sky_zenith, std::sqrt(up));
  const double cloud = value_noise(rd.y() / (rd.z() + 0.05), rd.x() / (rd.z() + 0.05), 1.2, sc.salt + 7);
  return mix(c, Rgb{0.95, 0.95, 0.97}, 0.6 * smoothstep(0.55, 0.85, cloud));
}

struct Chain {
  Eigen::Matrix<double, 3, 4> A;  // P2 * R0_rect * Tr_velo_to_cam (padded)
  Eigen::Matrix3d M_inv;
  Vec3 centre;                    // camera centre in velodyne coordinates
};

Chain camera_chain(const Calib& c) {
  Chain ch;
  ch.A = c.velo_to_image();
  const Eigen::Matrix3d m = ch.A.leftCols<3>();
  ch.M_inv = m.inverse();
  ch.centre = -ch.M_inv * ch.A.col(3);
  return ch;
}

uint64_t frame_seed(uint64_t seed, int index) {
  const uint64_t h = splitmix64(splitmix64(seed) ^ (0x5bd1e995ull * static_cast<uint64_t>(index + 1)));
  return h ^ (h >> 32);
}

}  // namespace

SynthFrame render_synthetic_frame(const SynthOptions& opt, int index) {
  if (opt.width < 16 || opt.height < 16)
    throw std::runtime_error("synth: width/height: expected at least 16x16, got " + std::to_string(opt.width) +
                             "x" + std::to_string(opt.height));
  if (index < 0 || index >= opt.frames)
    throw std::runtime_error("synth: frame index " + std::to_string(index) + " outside [0, " +
                             std::to_string(opt.frames) + ")");
  if (!(opt.lidar_azimuth_step_deg > 0) || !(opt.lidar_azimuth_fov_deg > 0) || opt.lidar_azimuth_fov_deg > 360)
    throw std::runtime_error("synth: lidar azimuth step/fov: expected step > 0 and 0 < fov <= 360");
  SynthFrame fr;
  fr.id = synthetic_frame_ids(opt.frames)[index];
  fr.category = fr.id.substr(0, fr.id.find('_'));
  fr.calib = kitti_um000000_calib(opt.width, opt.height);
  const uint64_t fseed = frame_seed(opt.seed, index);
  const Scene sc = make_scene(fr.category, fseed, fr.calib);
  fr.road = sc.road;
  const Chain ch = camera_chain(fr.calib);

  // Camera.
  const int W = opt.width, H = opt.height;
  fr.rgb.create(H, W, CV_8UC3);
  fr.surface.create(H, W, CV_8U);
  fr.depth.create(H, W, CV_32F);
  fr.shadow = cv::Mat::zeros(H, W, CV_8U);
  nn::Rng pixel_noise(splitmix64(fseed + 1));
  const double sun_up = std::max(0.0, sc.sun.z());
  const SunGrid sun_grid(sc);
  // Image rectangle of each object (its bounding cube's projected corners; the whole image when
  // the cube reaches behind the camera), and the objects that can cover each row.
  struct ImageRect {
    double u0, u1;
  };
  std::vector<ImageRect> rects(sc.objects.size());
  std::vector<std::vector<int>> row_objects(H);
  for (size_t i = 0; i < sc.objects.size(); ++i) {
    const Object& o = sc.objects[i];
    double u0 = kInf, u1 = -kInf, v0 = kInf, v1 = -kInf;
    bool behind = false;
    for (int corner = 0; corner < 8; ++corner) {
      const Vec3 q = o.bound_c + o.bound_r * Vec3(corner & 1 ? 1 : -1, corner & 2 ? 1 : -1, corner & 4 ? 1 : -1);
      const Eigen::Vector3d img = ch.A * Eigen::Vector4d(q.x(), q.y(), q.z(), 1.0);
      if (img.z() < 0.05) {
        behind = true;
        break;
      }
      u0 = std::min(u0, img.x() / img.z());
      u1 = std::max(u1, img.x() / img.z());
      v0 = std::min(v0, img.y() / img.z());
      v1 = std::max(v1, img.y() / img.z());
    }
    if (behind) u0 = v0 = -kInf, u1 = v1 = kInf;
    rects[i] = {u0 - 1, u1 + 1};
    const int r0 = static_cast<int>(std::max(0.0, std::floor(v0 - 1))), r1 = static_cast<int>(std::min(H - 1.0, std::ceil(v1 + 1)));
    for (int r = r0; r <= r1; ++r) row_objects[r].push_back(static_cast<int>(i));
  }
  std::vector<int> candidates;
  candidates.reserve(sc.objects.size());
  for (int v = 0; v < H; ++v) {
    cv::Vec3b* rgb_row = fr.rgb.ptr<cv::Vec3b>(v);
    uint8_t* id_row = fr.surface.ptr<uint8_t>(v);
    float* depth_row = fr.depth.ptr<float>(v);
    uint8_t* shadow_row = fr.shadow.ptr<uint8_t>(v);
    for (int u = 0; u < W; ++u) {
      const Vec3 rd = (ch.M_inv * Vec3(u + 0.5, v + 0.5, 1)).normalized();
      candidates.clear();
      for (int i : row_objects[v])
        if (u + 0.5 >= rects[i].u0 && u + 0.5 <= rects[i].u1) candidates.push_back(i);
      const Hit hit = trace(sc, ch.centre, rd, 400.0, candidates.data(), candidates.size());
      Rgb radiance;
      if (hit.id == kSky) {
        radiance = sky_colour(sc, rd);
        id_row[u] = kSky;
        depth_row[u] = 0;
      } else {
        const Vec3 p = ch.centre + hit.t * rd;
        Vec3 n = hit.normal;
        if (n.dot(rd) > 0) n = -n;
        const double lambert = std::max(0.0, n.dot(sc.sun));
        const bool shadow = lambert > 0 && in_shadow(sc, sun_grid, p + n * 0.02);
        shadow_row[u] = shadow;
        const Rgb albedo = surface_albedo(sc, hit, p);
        const double sky_vis = 0.6 + 0.4 * std::max(0.0, n.z());
        radiance = albedo * (sc.ambient_rgb * sky_vis + sc.sun_rgb * (shadow ? 0.0 : lambert));
        const double fog = 1 - std::exp(-hit.t / 350.0);
        radiance = mix(radiance, sc.sky_horizon * (0.8 + 0.4 * sun_up), fog);
        id_row[u] = hit.id;
        depth_row[u] = static_cast<float>(ch.A.row(2).dot(Eigen::Vector4d(p.x(), p.y(), p.z(), 1)));
      }
      // Vignetting and sensor noise, then a gamma curve.
      const double du = (u - 0.5 * W) / W, dv = (v - 0.5 * H) / W;
      const double vignette = 1 - 0.35 * (du * du + dv * dv);
      const double k = sc.exposure * vignette;
      auto tone = [&](double c) {
        const double lin = std::clamp(c * k, 0.0, 1.0);
        const double val = 255.0 * std::pow(lin, 1 / 2.2) + opt.image_noise_sigma * pixel_noise.normal();
        return static_cast<uint8_t>(std::clamp(std::lround(val), 0l, 255l));
      };
      rgb_row[u] = cv::Vec3b(tone(radiance.b), tone(radiance.g), tone(radiance.r));
    }
  }

  // Ground truth with the invalid band along road boundaries.
  fr.gt.create(H, W, CV_8UC3);
  const int band = std::max(0, opt.invalid_band_px);
  for (int v = 0; v < H; ++v) {
    for (int u = 0; u < W; ++u) {
      const bool road = is_road_surface(fr.surface.at<uint8_t>(v, u));
      bool boundary = false;
      for (int dv = -band; dv <= band && !boundary; ++dv)
        for (int du = -band; du <= band; ++du) {
          const int vv = v + dv, uu = u + du;
          if (vv < 0 || vv >= H || uu < 0 || uu >= W) continue;
          if (is_road_surface(fr.surface.at<uint8_t>(vv, uu)) != road) {
            boundary = true;
            break;
          }
        }
      fr.gt.at<cv::Vec3b>(v, u) = boundary ? cv::Vec3b(0, 0, 0) : road ? cv::Vec3b(255, 0, 255) : cv::Vec3b(0, 0, 255);
    }
  }

  // LiDAR: 64 beams, KITTI HDL-64E layout (upper block to -8.33 deg at 1/3 deg, lower block at 1/2 deg).
  double elevations[64];
  for (int b = 0; b < 32; ++b) elevations[b] = 2.0 - b * (10.33 / 31.0);
  for (int b = 0; b < 32; ++b) elevations[32 + b] = -8.83 - b * ((24.8 - 8.83) / 31.0);
  const int n_az = static_cast<int>(std::lround(opt.lidar_azimuth_fov_deg / opt.lidar_azimuth_step_deg));
  nn::Rng lidar_noise(splitmix64(fseed + 2));
  const Vec3 origin(0, 0, 0);
  std::vector<int> all_objects(sc.objects.size());
  for (size_t i = 0; i < all_objects.size(); ++i) all_objects[i] = static_cast<int>(i);
  fr.cloud.xyzi.reserve(static_cast<size_t>(n_az) * 64 * 4);
  for (int a = 0; a < n_az; ++a) {
    const double az = (0.5 * opt.lidar_azimuth_fov_deg - (a + 0.5) * opt.lidar_azimuth_step_deg) * kPi / 180;
    for (int b = 0; b < 64; ++b) {
      const double el = elevations[b] * kPi / 180;
      const Vec3 rd(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
      const Hit hit = trace(sc, origin, rd, opt.lidar_max_range_m, all_objects.data(), all_objects.size());
      const double noise = lidar_noise.normal() * opt.lidar_range_noise_m;
      const double drop_draw = lidar_noise.uniform();
      const double intensity_noise = lidar_noise.normal();
      if (hit.id == kSky || hit.t < 1.0) continue;
      if (drop_draw < opt.lidar_dropout) continue;
      const Vec3 p = origin + (hit.t + noise) * rd;
      const double intensity =
          std::clamp(surface_intensity(sc, hit, p) * (1 + 0.1 * intensity_noise), 0.0, 1.0);
      fr.cloud.xyzi.insert(fr.cloud.xyzi.end(), {static_cast<float>(p.x()), static_cast<float>(p.y()),
                                     static_cast<float>(p.z()), static_cast<float>(intensity)});
      fr.point_surface.push_back(hit.id);
    }
  }
  return fr;
}

}  // namespace roadfuse::data
