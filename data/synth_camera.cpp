// Synthetic scenes: the camera image, shaded per pixel ray through P2, and its ground truth
// (see data/synth_internal.h).
#include <opencv2/core.hpp>

#include <algorithm>
#include <cmath>
#include <vector>

#include "data/synth_internal.h"

namespace roadfuse::data::synth_detail {

namespace {

Rgb surface_albedo(const Scene& sc, const Hit& hit, const Vec3& p) {
  const double x = p.x(), y = p.y();
  const uint32_t salt = sc.salt;
  if (hit.object < 0) {
    const double fine = value_noise(x, y, 0.05, salt + 1) - 0.5;
    const double blotch = value_noise(x, y, 1.7, salt + 2) - 0.5;
    switch (hit.id) {
      case kRoad: {
        const double patch = value_noise(x, y, 6.0, salt + 3) > 0.72 ? -0.25 : 0.0;
        double tone = 1;
        if (!sc.patches.empty()) {
          const double s = y - sc.centre(x);
          for (const AsphaltPatch& patch_rect : sc.patches) {
            if (x < patch_rect.x0 || x > patch_rect.x1 || s < patch_rect.s0 || s > patch_rect.s1) continue;
            // A seam of tar around the repair.
            const double border = std::min({x - patch_rect.x0, patch_rect.x1 - x, s - patch_rect.s0, patch_rect.s1 - s});
            tone = border < 0.06 ? 0.45 : patch_rect.tone;
          }
        }
        return sc.road_albedo * (tone * (1 + 0.25 * fine + sc.road_patchiness * 2 * blotch + patch * sc.road_patchiness * 3));
      }
      case kParking: {
        const Side& side = y > sc.centre(x) ? sc.left : sc.right;
        if (side.bay_marked) {
          const double e = std::abs(y - sc.centre(x)) - sc.road.half_width;
          const bool line = std::fmod(x - side.bay_x0 + 1000 * side.bay_len, side.bay_len) < 0.12 || e < 0.12;
          if (line) return Rgb{0.7, 0.7, 0.68} * (0.8 + 0.3 * value_noise(x, y, 0.4, salt + 4));
        }
        return sc.parking_albedo * (1 + 0.25 * fine + sc.road_patchiness * 2 * blotch);
      }
      case kDriveway: return sc.driveway_albedo * (1 + 0.2 * fine + 0.2 * blotch);
      case kPerson: return Rgb{0.3, 0.3, 0.3};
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

}  // namespace

void render_camera(const Scene& sc, const SynthOptions& opt, uint64_t frame_seed, SynthFrame& fr) {
  const Chain ch = camera_chain(fr.calib);
  const int W = opt.width, H = opt.height;
  fr.rgb.create(H, W, CV_8UC3);
  fr.surface.create(H, W, CV_8U);
  fr.depth.create(H, W, CV_32F);
  fr.shadow = cv::Mat::zeros(H, W, CV_8U);
  nn::Rng pixel_noise(splitmix64(frame_seed + 1));
  const double sun_up = std::max(0.0, sc.sun.z());
  const SunGrid sun_grid(sc);
  const double noise_sigma = opt.image_noise_sigma * sc.noise_gain;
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
        const bool shadow = sc.realism.cast_shadows && lambert > 0 && in_shadow(sc, sun_grid, p + n * 0.02);
        shadow_row[u] = shadow;
        Rgb albedo = surface_albedo(sc, hit, p);
        const bool asphalt = hit.id == kRoad || hit.id == kLaneMarking || hit.id == kParking;
        const double wet = asphalt ? sc.wetness(p.x(), p.y()) : 0.0;
        if (wet > 0) albedo = albedo * (1 - 0.5 * wet);
        const double sky_vis = 0.6 + 0.4 * std::max(0.0, n.z());
        radiance = albedo * (sc.ambient_rgb * sky_vis + sc.sun_rgb * (shadow ? 0.0 : lambert));
        if (wet > 0) {
          // A wet film is a mirror: Fresnel-weighted sky, and the sun's glint unless shadowed.
          const Vec3 r = rd - 2 * rd.dot(n) * n;
          const double c = std::abs(rd.dot(n));
          const double fresnel = 0.02 + 0.98 * std::pow(1 - c, 5);
          radiance = radiance + sky_colour(sc, r) * (0.7 * wet * fresnel);
          if (!shadow) radiance = radiance + sc.sun_rgb * (wet * 4.0 * std::pow(std::max(0.0, r.dot(sc.sun)), 300));
        }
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
        const double val = 255.0 * std::pow(lin, 1 / 2.2) + noise_sigma * pixel_noise.normal();
        return static_cast<uint8_t>(std::clamp(std::lround(val), 0l, 255l));
      };
      rgb_row[u] = cv::Vec3b(tone(radiance.b), tone(radiance.g), tone(radiance.r));
    }
  }
}

void label_ground_truth(int invalid_band_px, SynthFrame& fr) {
  const int W = fr.surface.cols, H = fr.surface.rows;
  fr.gt.create(H, W, CV_8UC3);
  const int band = std::max(0, invalid_band_px);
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
}

void label_lane_ground_truth(const Scene& sc, SynthFrame& fr) {
  fr.lane_gt.release();
  if (!sc.ego_lane) return;
  const Chain ch = camera_chain(fr.calib);
  const int W = fr.gt.cols, H = fr.gt.rows;
  fr.lane_gt.create(H, W, CV_8UC3);
  for (int v = 0; v < H; ++v) {
    for (int u = 0; u < W; ++u) {
      const cv::Vec3b road = fr.gt.at<cv::Vec3b>(v, u);
      cv::Vec3b lane = road;  // invalid stays invalid, not road stays not lane
      if (road[0] == 255) {
        // The ground point the pixel shows, from its depth: A [p; 1] = depth (u, v, 1).
        const double d = fr.depth.at<float>(v, u);
        const Vec3 p = ch.centre + ch.M_inv * Vec3(d * (u + 0.5), d * (v + 0.5), d);
        const double s = p.y() - sc.centre(p.x());
        const bool in_lane = is_road_surface(fr.surface.at<uint8_t>(v, u)) && s >= sc.ego_right &&
                             s <= sc.ego_left && p.x() >= sc.road.x_begin && p.x() <= sc.road.x_end;
        lane = in_lane ? cv::Vec3b(255, 0, 255) : cv::Vec3b(0, 0, 255);
      }
      fr.lane_gt.at<cv::Vec3b>(v, u) = lane;
    }
  }
}

}  // namespace roadfuse::data::synth_detail
