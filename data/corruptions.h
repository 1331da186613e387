#pragma once
// Corruptions of the raw sensor inputs, for the robustness benchmark (roadfuse robustness) and
// robust training (data.augment.corruptions). They act before the LiDAR images are computed:
// camera ones on the full-resolution BGR image, LiDAR ones on the point cloud, the misalignment
// on Tr_velo_to_cam; the normal pipeline (data/lidar_images.h, data/cache.h) runs afterwards.
//
// Each corruption has five severities, 1 (mild) to 5 (severe), each fixed by one physical
// parameter (the table of corruptions(), documented in docs/ROBUSTNESS.md); severity 0 is the
// identity. Randomness comes only from nn::Rng seeded by corruption_seed(seed, name, severity,
// frame id), so a corrupted frame depends only on those and not on the order frames are read.
// A missing sensor (camera_missing, lidar_missing) also marks the frame so that the network
// input of that sensor is exactly zero (zero_sensor_planes), as a dropped stream in training.
#include <opencv2/core.hpp>

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "data/network_input.h"
#include "data/calib.h"
#include "data/frame.h"
#include "data/lidar_images.h"
#include "data/modality.h"
#include "data/pointcloud.h"

namespace roadfuse::data {

// Which sensors a corruption changes.
enum class CorruptionSensors { Camera, Lidar, Both };

struct CorruptionInfo {
  std::string_view name;
  CorruptionSensors sensors;
  std::string_view parameter;          // the physical parameter and its unit
  std::array<double, 5> severity;      // its value at severities 1..5
  std::string_view description;        // one line, for docs and --help
  // True when it can act on cached planes at training resolution (data.augment.corruptions).
  bool on_planes;
};

// Every corruption, in documented order: camera, LiDAR, both.
const std::vector<CorruptionInfo>& corruptions();
std::vector<std::string> corruption_names();
const CorruptionInfo* find_corruption(std::string_view name);
// Throws `unknown corruption "x" (expected one of night, over_exposure, ...)`, prefixed by `where`.
const CorruptionInfo& corruption(std::string_view name, const std::string& where = "corruption");

// "all" or a comma-separated list of names (none twice); errors name `where` and list the valid names.
std::vector<std::string> parse_corruption_list(const std::string& list, const std::string& where);
// "1-5", "3" or "1,3,5"; each in 0..5, none twice; errors name `where` and the valid range.
std::vector<int> parse_severities(const std::string& text, const std::string& where);
void check_severity(int severity, const std::string& where);

// True when a model with these data.inputs sees a change from the corruption: camera ones need
// "rgb", LiDAR ones and the misalignment (it moves LiDAR against the camera) a LiDAR input,
// "night_beams" either.
bool corruption_affects(const CorruptionInfo& info, const std::vector<std::string>& inputs);

// The HDL-64E beam (0 = top, 63 = bottom) of a point from its elevation angle (KITTI scans carry
// no ring number), with the two blocks where KITTI's scans put them: 32 beams evenly from +3.5
// to -8.0 deg and 32 from -8.5 to -23.65 deg.
int hdl64_beam(float x, float y, float z);

// The raw inputs of one frame.
struct RawInputs {
  cv::Mat image;      // CV_8UC3 BGR, full resolution
  PointCloud cloud;   // velodyne frame
  Calib calib;
  bool camera_missing = false;  // set by camera_missing: zero the camera planes
  bool lidar_missing = false;   // set by lidar_missing: zero the LiDAR planes
};

// Seed of one corrupted frame: a hash of (seed, name, severity, frame id).
uint64_t corruption_seed(uint64_t seed, std::string_view name, int severity, std::string_view frame_id);

// Applies `name` at `severity` (0 = identity) in place, drawing from nn::Rng(seed).
// Throws on an unknown name or a severity outside 0..5.
void corrupt(RawInputs& raw, std::string_view name, int severity, uint64_t seed);

// The camera corruptions with on_planes, on a BGR image of any size (the training-time path
// works at training resolution; fog and the misalignment need raw inputs and are refused).
void corrupt_image(cv::Mat& bgr, std::string_view name, int severity, uint64_t seed);

// Zeroes every plane of the modalities of `sensor` in a C x H x W input in data.inputs order.
void zero_sensor_planes(float* input, const std::vector<std::string>& inputs, int height, int width,
                        Sensor sensor);

// load_frame (data/lidar_images.h) with `name` at `severity` applied to the raw inputs, seeded
// by corruption_seed(seed, name, severity, id); camera_missing / lidar_missing tell which
// sensor planes the network input must have zeroed.
struct CorruptedFrame {
  Frame frame;
  bool camera_missing = false, lidar_missing = false;
};
// `clean_lidar`, when given, is the same frame loaded with the same options at severity 0 (its
// lidar maps, lidar_valid and lidar_warning are used): a camera-only corruption leaves the point
// cloud and calib alone, so its maps are taken from there instead of being computed again (the
// same values). Ignored for a corruption that changes the LiDAR or the calib.
CorruptedFrame load_corrupted_frame(const std::string& root, const std::string& split,
                                    const std::string& id, const LidarImageOptions& options,
                                    std::string_view name, int severity, uint64_t seed,
                                    const Frame* clean_lidar = nullptr);

// The network input of a corrupted frame: data::network_input (what the cache stores for an
// original sample), with the planes of a missing sensor set to exactly 0.
std::vector<float> corrupted_network_input(const CorruptedFrame& frame, const DataOptions& options,
                                           const FrameSource& source);

// Robust training on a cached sample (C x H x W planes in data.inputs order, RGB on [0, 1]), in
// place. From nn::Rng(seed): with probability augment.corruption_probability one of
// augment.corruptions at a severity uniform in 1..5 (a camera one on the RGB planes as 8-bit
// BGR at training resolution; camera_missing / lidar_missing zero that sensor's planes), then,
// with probability augment.modality_dropout and more than one input, one input drawn uniformly
// is set to 0. Planes of a sensor the inputs lack are left alone.
void corrupt_planes_online(const AugmentOptions& augment, uint64_t seed, float* input,
                           const std::vector<std::string>& inputs, int height, int width);

// The names allowed in data.augment.corruptions (those with on_planes).
std::vector<std::string> plane_corruption_names();

}  // namespace roadfuse::data
