#pragma once
// Data augmentation on aligned frames: every transform moves the RGB image, every LiDAR map,
// lidar_valid, road and valid together, so the modalities and the mask stay pixel-aligned.
//
// Geometric transforms interpolate linearly in the images and LiDAR maps and take the nearest
// pixel in the masks (road, valid, lidar_valid), so masks stay 0/1. Colour transforms touch RGB
// only. Randomness comes only from nn::Rng; a plan (which transforms, with what parameters) is
// drawn from a seed derived from (seed, source id, copy index) or (epoch seed, source id), so a
// sample does not depend on the order in which samples are built or on the thread count.
#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

#include "data/frame.h"
#include "nn/rng.h"

namespace roadfuse::data {

// Horizontal flip of every plane.
Frame mirror(const Frame& frame);

// Simard's elastic transform: dx, dy ~ uniform(-1, 1) per pixel (all of dx, then all of dy, in
// row-major order, from `rng`), each Gaussian-smoothed with `sigma`, times `alpha` pixels; the
// frame is resampled at (x + dx, y + dy) with cv::remap and BORDER_REPLICATE.
Frame elastic(const Frame& frame, double alpha, double sigma, nn::Rng& rng);

// RGB only: out = saturate(alpha * in + beta) with `in` on a [0, 1] scale (beta = 0.1 adds 25.5
// to an 8-bit value), rounded. LiDAR maps and masks are copied unchanged.
Frame brightness_contrast(const Frame& frame, double alpha, double beta);

// data.augment.* of a run config (checked by the schema in train/core/config.cpp).
struct AugmentOptions {
  std::string mode = "offline";  // "offline", "online" or "none"
  int copies = 10;               // offline: samples per source frame, original and mirror included
  bool mirror = true;
  double elastic_alpha = 34.0;
  double elastic_sigma = 4.0;
  double brightness = 0.2;  // beta in +-brightness
  double contrast = 0.2;    // alpha in 1 +- contrast
  // Robust training (data/corruptions.h corrupt_planes_online): applied to each training sample
  // as it is read, after the cache, in every mode; not part of the cache key.
  std::vector<std::string> corruptions;  // names with on_planes; one drawn per corrupted sample
  double corruption_probability = 0.5;   // share of samples corrupted (when corruptions is set)
  double modality_dropout = 0.0;         // probability of zeroing one whole input of a sample
};

// Which transforms one sample gets, in the order they are applied: mirror, elastic, colour.
struct AugmentPlan {
  bool mirror = false;
  bool elastic = false;
  uint64_t elastic_seed = 0;  // seeds the nn::Rng of the displacement field
  bool color = false;
  double contrast_alpha = 1.0;
  double brightness_beta = 0.0;
  bool identity() const { return !mirror && !elastic && !color; }
};

// Offline expansion: copy 0 is the original, copy 1 the mirror (when augment.mirror is on); every
// other copy is a random non-empty combination of the enabled transforms (each on with p = 1/2,
// drawn again when none is on), from a seed derived from (seed, source_id, copy).
// Throws when copy >= 1 needs a transform but every transform is disabled.
AugmentPlan offline_plan(const AugmentOptions& options, uint64_t seed,
                         const std::string& source_id, int copy);

// Online mode: each enabled transform independently with p = 1/2 (the identity is allowed), from
// a seed derived from (epoch_seed, source_id). Mode "none" always gives the identity.
AugmentPlan online_plan(const AugmentOptions& options, uint64_t epoch_seed,
                        const std::string& source_id);

// Applies a plan to a frame (the elastic sigma/alpha come from `options`).
Frame apply_plan(const Frame& frame, const AugmentPlan& plan, const AugmentOptions& options);

// The same plan on already normalised planes (used by online augmentation of cached samples):
// `input` is C x H x W float32, the planes [rgb_first, rgb_first + 3) are RGB on [0, 1] (or
// rgb_first < 0 when there is no RGB), road/valid are H x W uint8. Results are written in place.
void apply_plan_to_planes(const AugmentPlan& plan, const AugmentOptions& options, float* input,
                          int channels, int rgb_first, uint8_t* road, uint8_t* valid, int height,
                          int width);

// The elastic displacement maps (absolute sampling positions for cv::remap, CV_32F), so frames and
// planes share one definition.
void elastic_maps(int height, int width, double alpha, double sigma, nn::Rng& rng, cv::Mat& map_x,
                  cv::Mat& map_y);

}  // namespace roadfuse::data
