// Synthetic scenes: rays against the scene (see data/synth_internal.h). The camera rays, their
// shadow rays and the LiDAR beams all go through here.
#include <algorithm>
#include <cmath>
#include <vector>

#include "data/synth_internal.h"

namespace roadfuse::data::synth_detail {

namespace {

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

// Ray march through the slab [hmin, hmax] above the base plane, then bisect the crossing.
bool trace_ground(const Scene& sc, const Vec3& ro, const Vec3& rd, double tmax, double& t_hit) {
  const double g0 = ro.z() - sc.plane_z(ro.x(), ro.y());
  const double g1 = rd.z() - sc.road.plane_zx * rd.x() - sc.road.plane_zy * rd.y();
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

}  // namespace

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

SunGrid::SunGrid(const Scene& sc) {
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

const std::vector<int>* SunGrid::at(const Vec3& p) const {
  if (cells.empty()) return nullptr;
  const double a = (p.dot(e1) - a0) / cell, b = (p.dot(e2) - b0) / cell;
  if (a < 0 || b < 0 || a >= na || b >= nb) return nullptr;
  return &cells[static_cast<size_t>(a) * nb + static_cast<size_t>(b)];
}

bool in_shadow(const Scene& sc, const SunGrid& grid, const Vec3& p) {
  const std::vector<int>* cell = grid.at(p);
  if (!cell) return false;
  double t;
  Vec3 n;
  for (int i : *cell)
    if (hit_object(sc.objects[i], p, sc.sun, 300.0, t, n)) return true;
  return false;
}

}  // namespace roadfuse::data::synth_detail
