// Synthetic scenes: the 64-beam LiDAR scan from the velodyne origin (see data/synth_internal.h).
//
// What a Velodyne HDL-64E loses and how it is modelled (docs/SYNTH.md has the sources):
//  - received power ~ reflectivity x incidence factor / range^2; a return is detected with a
//    probability rising smoothly around the power a 10 % target gives at 50 m (the HDL-64E
//    data sheet: 50 m on pavement, 120 m on cars and foliage), so dark asphalt seen at a grazing
//    angle thins out first and the far rings on the road break up;
//  - specular surfaces: car glass and wet asphalt send most of the beam away;
//  - the ego car: its roof and bonnet block the steepest beams close to the sensor;
//  - range noise along the beam (sigma ~2 cm) and a small random loss on top.
#include <algorithm>
#include <cmath>
#include <vector>

#include "data/synth_internal.h"

namespace roadfuse::data::synth_detail {

namespace {

// Reflectivity of the surface at p, in [0, 1] (what KITTI's intensity roughly reports).
double surface_reflectivity(const Scene& sc, const Hit& hit, const Vec3& p) {
  if (hit.object >= 0) return sc.objects[hit.object].intensity;
  switch (hit.id) {
    case kRoad:
    case kParking: return sc.road_intensity * (0.85 + 0.3 * value_noise(p.x(), p.y(), 0.5, sc.salt + 5));
    case kLaneMarking: return 0.75;
    case kCurb: return 0.35;
    case kSidewalk:
    case kDriveway: return sc.walk_intensity;
    case kGrass: return 0.45;
    case kGravel: return 0.3;
    default: return 0.38;
  }
}

// The ego car in velodyne coordinates (the HDL-64E sits on the roof rack of KITTI's Passat,
// 1.73 m above the road): roof behind the sensor, bonnet ahead of it.
Object ego_box(double x0, double x1, double half_y, double z0, double z1) {
  Object o{};
  o.shape = Shape::kBox;
  o.id = kCar;
  o.c = Vec3((x0 + x1) / 2, 0, (z0 + z1) / 2);
  o.half = Vec3((x1 - x0) / 2, half_y, (z1 - z0) / 2);
  o.cos_yaw = 1;
  o.sin_yaw = 0;
  o.bound_c = o.c;
  o.bound_r = o.half.norm();
  return o;
}

}  // namespace

void scan_lidar(const Scene& sc, const SynthOptions& opt, uint64_t frame_seed, SynthFrame& fr) {
  const SynthRealism& real = sc.realism;
  // LiDAR: 64 beams, KITTI HDL-64E layout (upper block to -8.33 deg at 1/3 deg, lower block at 1/2 deg).
  double elevations[64];
  for (int b = 0; b < 32; ++b) elevations[b] = 2.0 - b * (10.33 / 31.0);
  for (int b = 0; b < 32; ++b) elevations[32 + b] = -8.83 - b * ((24.8 - 8.83) / 31.0);
  const int n_az = static_cast<int>(std::lround(opt.lidar_azimuth_fov_deg / opt.lidar_azimuth_step_deg));
  nn::Rng lidar_noise(splitmix64(frame_seed + 2));
  const Vec3 origin(0, 0, 0);
  const Object ego[2] = {ego_box(-3.2, 0.35, 0.9, -1.45, -0.27), ego_box(0.35, 1.75, 0.85, -1.45, -0.80)};
  std::vector<int> all_objects(sc.objects.size());
  for (size_t i = 0; i < all_objects.size(); ++i) all_objects[i] = static_cast<int>(i);
  fr.cloud.xyzi.reserve(static_cast<size_t>(n_az) * 64 * 4);
  // Power of a 10 % Lambertian target at 50 m, normal incidence: the detection threshold.
  const double reference_power = 0.10 / (50.0 * 50.0);
  for (int a = 0; a < n_az; ++a) {
    const double az = (0.5 * opt.lidar_azimuth_fov_deg - (a + 0.5) * opt.lidar_azimuth_step_deg) * kPi / 180;
    for (int b = 0; b < 64; ++b) {
      const double el = elevations[b] * kPi / 180;
      const Vec3 rd(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
      // Every ray draws the same four numbers, so an element switched off changes nothing else.
      const double noise = lidar_noise.normal() * opt.lidar_range_noise_m;
      const double drop_draw = lidar_noise.uniform();
      const double intensity_noise = lidar_noise.normal();
      const double detect_draw = lidar_noise.uniform();
      if (real.lidar_blind_zone && rd.z() < -0.3) {
        double t;
        Vec3 n;
        if (hit_object(ego[0], origin, rd, 5.0, t, n) || hit_object(ego[1], origin, rd, 5.0, t, n)) continue;
      }
      const Hit hit = trace(sc, origin, rd, opt.lidar_max_range_m, all_objects.data(), all_objects.size());
      if (hit.id == kSky || hit.t < 1.0) continue;
      if (drop_draw < opt.lidar_dropout) continue;
      const Vec3 p_true = origin + hit.t * rd;
      const double reflectivity = surface_reflectivity(sc, hit, p_true);
      const double cos_incidence = std::min(1.0, std::abs(hit.normal.dot(rd)));
      if (real.lidar_return_loss) {
        // Rough surfaces scatter some light back even at grazing incidence.
        const double power = reflectivity * (0.15 + 0.85 * cos_incidence) / (hit.t * hit.t);
        double p_detect = smoothstep(0.5, 1.5, power / reference_power);
        if (hit.object >= 0 && sc.objects[hit.object].texture == Texture::kGlass) p_detect *= 0.3;
        if (hit.id == kRoad || hit.id == kLaneMarking || hit.id == kParking)
          p_detect *= 1 - 0.85 * sc.wetness(p_true.x(), p_true.y());
        if (detect_draw >= p_detect) continue;
      }
      const Vec3 p = origin + (hit.t + (real.lidar_range_noise ? noise : 0.0)) * rd;
      double intensity = reflectivity;
      // KITTI's intensity falls with the incidence angle and, less, with range.
      if (real.lidar_intensity) intensity *= (0.35 + 0.65 * cos_incidence) * (1 - 0.3 * std::min(1.0, hit.t / 80.0));
      intensity = std::clamp(intensity * (1 + 0.1 * intensity_noise), 0.0, 1.0);
      fr.cloud.xyzi.insert(fr.cloud.xyzi.end(), {static_cast<float>(p.x()), static_cast<float>(p.y()),
                                     static_cast<float>(p.z()), static_cast<float>(intensity)});
      fr.point_surface.push_back(hit.id);
    }
  }
}

}  // namespace roadfuse::data::synth_detail
