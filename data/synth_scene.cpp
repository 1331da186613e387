// Synthetic scenes: the random scene of one frame, i.e. the ground height field, the road and its
// sides, the objects and the light (see data/synth_internal.h). Every draw comes from the frame's
// Dice in a fixed order, so a scene depends on (seed, frame index) only.
#include <algorithm>
#include <cmath>
#include <string>

#include "data/synth_internal.h"

namespace roadfuse::data::synth_detail {

// ---------------------------------------------------------------------------------------------
// The ground height field.

GroundSample ground(const Scene& sc, double x, double y) {
  const double s = y - sc.centre(x);
  const double hw = sc.road.half_width;
  double e = std::abs(s) - hw;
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
  const int sign = s > 0 ? 1 : -1;
  const Side& side = sign > 0 ? sc.left : sc.right;
  const double edge = base - sc.crown;
  // A side road: road across its width; beside it the side's profile follows its edges, so its
  // curbs and sidewalks turn the corner.
  for (const SynthSideRoad& r : sc.road.side_roads) {
    if (r.side != sign) continue;
    const double d = std::abs(x - r.x_centre) - r.half_width;
    if (d <= 0) return {edge, kRoad};
    e = std::min(e, d);
  }
  if (side.bay && x >= side.bay_x0 && x <= side.bay_x1) {
    if (e <= side.bay_w) return {edge, kParking};
    e -= side.bay_w;
  }
  GroundSample g{edge, kGravel};
  if (side.curb) {
    // A driveway lowers the curb to 2.5 cm and ramps back up to the sidewalk's height across it.
    double lowered = 0;
    bool in_driveway = false;
    for (const Driveway& d : side.driveways) {
      const double a = std::abs(x - d.x) - d.half_len;
      if (a >= 1.0) continue;
      lowered = std::max(lowered, 1 - smoothstep(0.0, 1.0, a));
      in_driveway |= a < 0;
    }
    const double curb_h = side.curb_h - (side.curb_h - 0.025) * lowered;
    g.h = edge + curb_h * smoothstep(0.0, 0.02, e);
    if (e < side.curb_w) {
      g.id = kCurb;
    } else if (e < side.curb_w + side.walk_w) {
      g.id = in_driveway ? kDriveway : kSidewalk;
      if (lowered > 0) g.h += (side.curb_h - curb_h) * (e - side.curb_w) / side.walk_w;
    } else {
      const double n = value_noise(x, y, 2.5, sc.salt + 11) + 0.5 * value_noise(x, y, 0.7, sc.salt + 12);
      g.h = edge + side.curb_h - 0.04 + side.verge_amp * n;
      g.id = kGrass;
    }
  } else if (side.flush) {
    // Gravel and grass at the road's height: only the camera sees where the road ends.
    const double n = value_noise(x, y, 0.3, sc.salt + 13);
    if (e < side.shoulder_w) {
      g.h = edge + 0.005 * n;
    } else {
      const double v = value_noise(x, y, 2.5, sc.salt + 11) + 0.5 * value_noise(x, y, 0.7, sc.salt + 12);
      g.h = edge + side.verge_amp * (v - 0.75) * smoothstep(side.shoulder_w, side.shoulder_w + 3.0, e);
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

// ---------------------------------------------------------------------------------------------
// Scene generation.

namespace {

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

Side random_side(Dice& dice, const std::string& cat, const SynthRealism& realism) {
  Side side;
  side.curb = dice.chance(cat == "uu" ? 0.35 : 0.92);
  side.curb_h = dice.uni(0.10, 0.15);
  side.curb_w = dice.uni(0.15, 0.25);
  side.walk_w = dice.uni(1.5, 4.0);
  side.shoulder_w = dice.uni(0.3, 1.5);
  side.verge_amp = dice.uni(0.02, 0.10);
  // Most verges without a curb are level with the road (rural lanes, unkerbed urban streets).
  const bool flush = dice.chance(0.75);
  side.flush = !side.curb && flush && realism.flush_verges;
  if (side.flush) side.verge_amp *= 0.25;
  return side;
}

}  // namespace

Scene make_scene(const std::string& category, uint64_t frame_seed, const Calib& calib,
                 const SynthRealism& realism) {
  Dice dice(frame_seed);
  Scene sc;
  sc.category = category;
  sc.realism = realism;
  sc.salt = static_cast<uint32_t>(dice.rng.next_u32());

  // Base plane from Tr_cam_to_road: the road frame's y (down) is 0 on the road.
  {
    // Tr_cam_to_road maps rectified camera coordinates, so the chain includes R0_rect.
    const Eigen::RowVector4d road_y = calib.Tr_cam_to_road->row(1);
    const Eigen::RowVector4d plane = road_y * calib.velo_to_rect_cam();  // 0 on the road
    sc.road.plane_z0 = -plane(3) / plane(2);
    sc.road.plane_zx = -plane(0) / plane(2);
    sc.road.plane_zy = -plane(1) / plane(2);
  }
  // Slopes: the road ahead pitched (grade) and rolled (crossfall) against the plane the car
  // stands on, which is the calibrated one; the plane still passes under the car at x = 0.
  {
    const double pitch = dice.uni(-0.035, 0.035), roll = dice.uni(-0.015, 0.015);
    if (realism.slopes) {
      sc.road.plane_zx += pitch;
      sc.road.plane_zy += roll;
    }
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
    const bool edge_lines = dice.chance(0.6);
    if (edge_lines) {
      sc.markings.push_back({sc.road.half_width - 0.3, line_w, 0, 0, 0});
      sc.markings.push_back({-sc.road.half_width + 0.3, line_w, 0, 0, 0});
    }
    // The right lane, from the centre line to the right edge line or the road edge.
    sc.ego_lane = true;
    sc.ego_left = -line_w / 2;
    sc.ego_right = edge_lines ? -sc.road.half_width + 0.3 + line_w / 2 : -sc.road.half_width;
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
  if (!realism.lane_markings) sc.markings.clear();
  sc.left = random_side(dice, category, realism);
  sc.right = random_side(dice, category, realism);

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
  if (!realism.drops) {
    sc.left.drop = sc.right.drop = false;
    sc.bridge = false;
  }
  // Side roads (intersections), parking bays and driveways, drawn whether on or not.
  {
    const bool has_side_road = dice.chance(category == "uu" ? 0.3 : 0.4);
    const int side_road_sign = dice.chance(0.5) ? 1 : -1;
    const double side_road_x = dice.uni(12, 45), side_road_hw = dice.uni(2.5, 4.5);
    const bool second_side_road = dice.chance(0.3);
    const double second_x = side_road_x + dice.uni(-2, 2);
    Side& sr_side = side_road_sign > 0 ? sc.left : sc.right;
    Side& other_side = side_road_sign > 0 ? sc.right : sc.left;
    if (realism.side_roads && has_side_road && !sc.bridge) {
      if (!sr_side.drop) sc.road.side_roads.push_back({side_road_sign, side_road_x, side_road_hw});
      if (second_side_road && !other_side.drop)
        sc.road.side_roads.push_back({-side_road_sign, second_x, side_road_hw});
    }
    for (Side* side : {&sc.left, &sc.right}) {
      const bool bay = dice.chance(category == "uu" ? 0.25 : 0.35);
      const double x0 = dice.uni(-5, 30), len = dice.uni(15, 50);
      const bool lot = dice.chance(0.2);  // a car park or other road area rather than a lane
      const double w = lot ? dice.uni(5, 12) : dice.uni(2.0, 2.6);
      const bool marked = dice.chance(category == "uu" ? 0.2 : 0.5);
      const double bay_len = dice.uni(5.0, 6.0);
      if (realism.parking_bays && bay && !sc.bridge && !side->drop) {
        side->bay = true;
        side->bay_x0 = x0;
        side->bay_x1 = x0 + len;
        side->bay_w = w;
        side->bay_marked = marked;
        side->bay_len = bay_len;
      }
      const int driveways = dice.below(category == "uu" ? 3 : 4);
      for (int k = 0; k < driveways; ++k) {
        const double x = dice.uni(4, 60), half_len = dice.uni(1.5, 3.0);
        if (realism.driveways && side->curb) side->driveways.push_back({x, half_len});
      }
    }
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
  static const Rgb pavings[] = {{0.38, 0.37, 0.36}, {0.42, 0.30, 0.26}, {0.30, 0.30, 0.31}, {0.48, 0.46, 0.42}};
  // One of four pavings (concrete, red brick, dark and light stone), its tone varied.
  const auto random_paving = [&dice] { return jitter(dice, pavings[dice.below(4)], 0.12); };
  {
    const bool asphalt_walk = dice.chance(0.3);
    const Rgb paving = random_paving();
    const double k = dice.uni(0.95, 1.25);
    sc.walk_paving = !(asphalt_walk && realism.road_like_pavements);
    sc.walk_albedo = sc.walk_paving ? paving : sc.road_albedo * k;
  }
  {
    const bool paved_bay = dice.chance(0.3);
    const Rgb paving = random_paving();
    const double k = dice.uni(0.8, 1.25);
    sc.parking_albedo = paved_bay ? paving : sc.road_albedo * k;
    const bool asphalt_drive = dice.chance(0.5);
    const Rgb drive_paving = random_paving();
    const double kd = dice.uni(0.9, 1.2);
    sc.driveway_albedo = asphalt_drive ? sc.road_albedo * kd : drive_paving;
  }
  {
    const int patches = dice.below(7);
    for (int k = 0; k < patches; ++k) {
      AsphaltPatch p;
      p.x0 = dice.uni(4, 70);
      p.x1 = p.x0 + dice.uni(1.5, 12);
      p.s0 = dice.uni(-sc.road.half_width, sc.road.half_width - 0.8);
      p.s1 = p.s0 + dice.uni(0.8, 4.0);
      p.tone = dice.chance(0.6) ? dice.uni(0.5, 0.75) : dice.uni(1.3, 1.9);
      if (realism.asphalt_patches) sc.patches.push_back(p);
    }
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
  {
    const double extreme = dice.uni(0, 1), over = dice.uni(1.5, 2.2), under = dice.uni(0.35, 0.55);
    if (realism.exposure_extremes && extreme < 0.06) {
      sc.exposure *= over;
    } else if (realism.exposure_extremes && extreme < 0.12) {
      sc.exposure *= under;
      sc.noise_gain = 1 / under;  // the gain that brightens the image amplifies its noise
    }
  }
  {
    const bool wet = dice.chance(0.2);
    sc.wet_cell = dice.uni(2.0, 6.0);
    sc.wet_threshold = dice.uni(0.45, 0.7);
    sc.wet = wet && realism.wet_patches;
  }

  // Objects beside the road.
  const double x_far = 90;
  for (int side_sign : {1, -1}) {
    // Nothing stands on a bridge's approach or across a side road.
    auto blocked_span = [&](double x0, double x1) {
      if (sc.bridge && x1 > sc.bridge_x0 - 4 && x0 < sc.bridge_x1 + 4) return true;
      for (const SynthSideRoad& r : sc.road.side_roads)
        if (r.side == side_sign && x1 > r.x_centre - r.half_width - 1 && x0 < r.x_centre + r.half_width + 1) return true;
      return false;
    };
    auto blocked = [&](double x) { return blocked_span(x - 2, x + 2); };
    const Side& side = side_sign > 0 ? sc.left : sc.right;
    // Objects beside a parking bay stand beyond it.
    auto bay_offset = [&](double x) {
      return side.bay && x >= side.bay_x0 - 1 && x <= side.bay_x1 + 1 ? side.bay_w : 0.0;
    };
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
        if (!blocked_span(x, x + len)) {
          const double depth = dice.uni(8, 14), height = dice.uni(5, 20);
          const Vec3 front = beside_road(sc, xc, side_sign, row_e + bay_offset(xc));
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
        if (blocked_span(x, x + 6.1)) continue;
        const Vec3 c = beside_road(sc, x + 3, side_sign, row_e + thick / 2 + bay_offset(x + 3)) +
                       Vec3(0, 0, height / 2 - 0.2);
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
          const Vec3 base = beside_road(sc, x, side_sign, tree_e + dice.uni(0, 1.5) + bay_offset(x));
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
        if (blocked(x)) continue;
        const Vec3 base = beside_road(sc, x, side_sign, pole_e + bay_offset(x));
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
  // A car parked where a bay is stands in the bay.
  const int parked = dice.below(category == "uu" ? 4 : 6);
  for (int k = 0; k < parked; ++k) {
    const int sign = dice.chance(0.6) ? -1 : 1;
    const double x = dice.uni(6, 70), inset = dice.uni(0.9, 1.2);
    const Side& side = sign > 0 ? sc.left : sc.right;
    const bool in_bay = side.bay && x > side.bay_x0 + 2.5 && x < side.bay_x1 - 2.5;
    add_car(sc, dice, x, sign * (sc.road.half_width + (in_bay ? std::min(side.bay_w, 2.4) - inset : -inset)));
  }
  for (const Side* side : {&sc.left, &sc.right}) {
    if (!side->bay) continue;
    const int sign = side == &sc.left ? 1 : -1;
    for (double x = side->bay_x0 + 3; x < side->bay_x1 - 3; x += side->bay_len)
      if (dice.chance(0.55)) add_car(sc, dice, x, sign * (sc.road.half_width + std::min(side->bay_w, 2.4) / 2 + 0.1));
  }
  const int moving = dice.below(4);
  for (int k = 0; k < moving; ++k) {
    const double s = dice.uni(-sc.road.half_width + 1.2, sc.road.half_width - 1.2);
    add_car(sc, dice, dice.uni(10, 80), s);
  }
  // Pedestrians on the sidewalks and cyclists at the road edge (people).
  const int people = dice.below(4);
  for (int k = 0; k < people; ++k) {
    const int sign = dice.chance(0.5) ? 1 : -1;
    const bool cyclist = dice.chance(0.4);
    const double x = dice.uni(6, 45), height = dice.uni(1.5, 1.85), radius = dice.uni(0.2, 0.28);
    const Side& side = sign > 0 ? sc.left : sc.right;
    const double e = cyclist ? -dice.uni(0.5, 0.9) : side.walk_end() * dice.uni(0.3, 0.9);
    static const Rgb clothes[] = {{0.1, 0.1, 0.12}, {0.5, 0.1, 0.1}, {0.15, 0.2, 0.45}, {0.7, 0.7, 0.65}, {0.35, 0.3, 0.2}};
    const Rgb albedo = jitter(dice, clothes[dice.below(5)], 0.15);
    if (!realism.people) continue;
    const Vec3 base = beside_road(sc, x, sign, e);
    // On the road the body starts 15 cm up, as a car's (legs and wheels are thinner than a pixel).
    const double z0 = base.z() + (cyclist ? 0.15 : 0.0);
    sc.objects.push_back(make_cylinder(kPerson, base.x(), base.y(), z0, radius, height - radius, albedo, 0.3));
    sc.objects.push_back(make_sphere(kPerson, Vec3(base.x(), base.y(), z0 + height - radius * 0.6), radius * 0.6,
                                     jitter(dice, {0.45, 0.33, 0.25}, 0.2), 0.3, 0));
    sc.objects.back().texture = Texture::kPlain;
    if (cyclist)
      sc.objects.push_back(make_box(kPerson, Vec3(base.x(), base.y(), base.z() + 0.48), Vec3(0.85, 0.04, 0.33),
                                    road_yaw(sc, x), Rgb{0.08, 0.08, 0.08}, 0.25, Texture::kPlain, 0));
  }
  return sc;
}

}  // namespace roadfuse::data::synth_detail
