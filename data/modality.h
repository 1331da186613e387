#pragma once
// The one table of input modalities: what each is, how many network channels it has, how it is
// computed from a frame and how it is normalised. The config schema's allowed data.inputs, the
// cache's record layout, the frame loader and the model's per-stream input channels all read it,
// so a new modality (a normal map, say) is one row here plus the code that computes it.
#include <opencv2/core.hpp>

#include <string>
#include <string_view>
#include <vector>

namespace roadfuse::data {

struct LidarImages;
struct LidarImageOptions;

enum class Sensor { Camera, Lidar };

struct Modality {
  std::string_view name;         // as written in data.inputs
  int channels;                  // network input channels
  Sensor sensor;
  std::string_view description;  // one line, for docs and --help
  // The dense map of make_lidar_images() this modality is (nullptr for the camera image).
  cv::Mat LidarImages::*lidar_map;
  // Raw values -> the network's input range, CV_32F (see normalize_modality; only "adi" reads
  // the options, for adi_scale).
  cv::Mat (*normalize)(const cv::Mat& raw, const LidarImageOptions& options);
  // The bird's-eye-view LiDAR grid (data/bev.h make_lidar_bev, LidarBev::stacked), for models in
  // data.view "bev" only.
  bool bev_grid = false;
};

// Every modality, in documented order: rgb, alt, adi, depth, intensity, lidar_bev.
const std::vector<Modality>& modalities();
std::vector<std::string> modality_names();

// The row of `name`, or nullptr.
const Modality* find_modality(std::string_view name);
// The row of `name`; throws `unknown modality "x" (expected one of "rgb", "alt", ...)`.
const Modality& modality(std::string_view name);

// Sum of the channels of `inputs` (throws on an unknown name).
int input_channels(const std::vector<std::string>& inputs);

// True when one of `inputs` is a LiDAR modality (throws on an unknown name).
bool uses_lidar(const std::vector<std::string>& inputs);

// True when `name` is a map of the BEV LiDAR grid (needs data.view "bev"; throws on an unknown name).
bool is_bev_modality(std::string_view name);

// Checks a data.inputs list: at least one entry, every one known, none twice. Errors start with
// "data.inputs".
void check_inputs(const std::vector<std::string>& inputs);

}  // namespace roadfuse::data
