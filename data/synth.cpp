// Synthetic KITTI-format scenes: the public entry points (see data/synth.h).
#include "data/synth.h"

#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "data/synth_internal.h"

namespace roadfuse::data {

const char* surface_name(SurfaceId id) {
  static const char* names[kSurfaceCount] = {"sky",      "road",     "lane_marking", "curb",
                                             "sidewalk", "grass",    "gravel",       "low_ground",
                                             "car",      "building", "wall",         "pole",
                                             "trunk",    "foliage",  "railing",      "parking",
                                             "driveway", "person"};
  return id < kSurfaceCount ? names[id] : "unknown";
}

bool SynthRoadGeometry::contains(double x, double y, double margin) const {
  if (x < x_begin || x > x_end) return false;
  const double s = y - (c0 + c1 * x + c2 * x * x);
  if (std::abs(s) <= half_width + margin) return true;
  for (const SynthSideRoad& r : side_roads)
    if (s * r.side > 0 && std::abs(x - r.x_centre) <= r.half_width + margin) return true;
  return false;
}

const std::vector<SynthElement>& synth_elements() {
  using R = SynthRealism;
  static const std::vector<SynthElement> table = {
      {"lidar_range_noise", &R::lidar_range_noise, "LiDAR range noise along the beam (sigma 2 cm)"},
      {"lidar_return_loss", &R::lidar_return_loss,
       "LiDAR returns lost by received power (dark, far, grazing) and on glass and wet asphalt"},
      {"lidar_blind_zone", &R::lidar_blind_zone, "the ego car's roof and bonnet block the steepest beams"},
      {"lidar_intensity", &R::lidar_intensity, "LiDAR intensity falls with incidence angle and range"},
      {"flush_verges", &R::flush_verges, "verges without a curb are gravel/grass at road height"},
      {"driveways", &R::driveways, "lowered curbs at driveways (sidewalk nearly flush with the road)"},
      {"parking_bays", &R::parking_bays, "parking lanes, bays and car parks at road height (not road)"},
      {"slopes", &R::slopes, "the road plane pitched (up to 3.5 %) and rolled against the calibrated one"},
      {"drops", &R::drops, "embankments and bridges: ground metres below the road"},
      {"cast_shadows", &R::cast_shadows, "hard sun shadows of buildings, trees, poles, cars"},
      {"road_like_pavements", &R::road_like_pavements, "sidewalks in asphalt close to the road's colour"},
      {"wet_patches", &R::wet_patches, "wet asphalt: darker, mirrors the sky and the sun; LiDAR loses it"},
      {"asphalt_patches", &R::asphalt_patches, "road repairs in darker or lighter asphalt with tar seams"},
      {"lane_markings", &R::lane_markings, "lane paint on um/umm roads"},
      {"exposure_extremes", &R::exposure_extremes, "over- and under-exposed frames (noise rises with gain)"},
      {"side_roads", &R::side_roads, "intersections: side roads branching off (road in the ground truth)"},
      {"people", &R::people, "pedestrians on sidewalks, cyclists at the road edge"},
  };
  return table;
}

void disable_synth_elements(SynthRealism& realism, const std::vector<std::string>& names) {
  for (const std::string& name : names) {
    if (name == "all") {
      for (const SynthElement& e : synth_elements()) realism.*e.flag = false;
      continue;
    }
    bool found = false;
    for (const SynthElement& e : synth_elements())
      if (name == e.name) {
        realism.*e.flag = false;
        found = true;
      }
    if (!found) {
      std::string expected;
      for (const SynthElement& e : synth_elements()) expected += std::string(expected.empty() ? "" : ", ") + e.name;
      throw std::runtime_error("synth: --without: unknown element \"" + name + "\" (expected \"all\" or one of " +
                               expected + ")");
    }
  }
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

// Mixes (seed, index) only, so a frame does not depend on which thread renders it or when.
uint64_t frame_seed(uint64_t seed, int index) {
  using synth_detail::splitmix64;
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
  const synth_detail::Scene sc = synth_detail::make_scene(fr.category, fseed, fr.calib, opt.realism);
  fr.road = sc.road;
  // The camera and the LiDAR draw their noise from their own streams of fseed, so the order of
  // these calls does not matter.
  synth_detail::render_camera(sc, opt, fseed, fr);
  synth_detail::label_ground_truth(opt.invalid_band_px, fr);
  synth_detail::label_lane_ground_truth(sc, fr);
  synth_detail::scan_lidar(sc, opt, fseed, fr);
  return fr;
}

}  // namespace roadfuse::data
