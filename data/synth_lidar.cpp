// Synthetic scenes: the 64-beam LiDAR scan from the velodyne origin (see data/synth_internal.h).
#include <algorithm>
#include <cmath>
#include <vector>

#include "data/synth_internal.h"

namespace roadfuse::data::synth_detail {

namespace {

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

}  // namespace

void scan_lidar(const Scene& sc, const SynthOptions& opt, uint64_t frame_seed, SynthFrame& fr) {
  // LiDAR: 64 beams, KITTI HDL-64E layout (upper block to -8.33 deg at 1/3 deg, lower block at 1/2 deg).
  double elevations[64];
  for (int b = 0; b < 32; ++b) elevations[b] = 2.0 - b * (10.33 / 31.0);
  for (int b = 0; b < 32; ++b) elevations[32 + b] = -8.83 - b * ((24.8 - 8.83) / 31.0);
  const int n_az = static_cast<int>(std::lround(opt.lidar_azimuth_fov_deg / opt.lidar_azimuth_step_deg));
  nn::Rng lidar_noise(splitmix64(frame_seed + 2));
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
}

}  // namespace roadfuse::data::synth_detail
