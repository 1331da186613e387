// A frame as the network reads it (data/network_input.h).
#include "data/network_input.h"

#include <opencv2/imgproc.hpp>

#include <stdexcept>

#include "data/modality.h"

namespace roadfuse::data {

Frame resize_frame(const Frame& f, int height, int width) {
  const cv::Size size(width, height);
  Frame out;
  out.id = f.id;
  out.category = f.category;
  auto resize = [&](const cv::Mat& in, int interpolation) {
    if (in.empty()) return cv::Mat();
    cv::Mat r;
    cv::resize(in, r, size, 0, 0, interpolation);
    return r;
  };
  out.rgb = resize(f.rgb, cv::INTER_AREA);
  // Masks take the pixel nearest each target pixel's centre: plain INTER_NEAREST samples the
  // top-left of each 6x6 block, which shifts the labels by ~2.5 pixels against the image.
  out.road = resize(f.road, cv::INTER_NEAREST_EXACT);
  out.valid = resize(f.valid, cv::INTER_NEAREST_EXACT);
  out.lidar_valid = resize(f.lidar_valid, cv::INTER_NEAREST_EXACT);
  // Shrinking LiDAR maps by area averaging keeps thin structures such as the curb lines of the
  // ADI, which point sampling (INTER_LINEAR at a 6x reduction) would mostly skip.
  const bool shrinking = width < f.rgb.cols || height < f.rgb.rows;
  for (const auto& [name, map] : f.lidar)
    out.lidar[name] = resize(map, shrinking ? cv::INTER_AREA : cv::INTER_LINEAR);
  return out;
}

void write_input_planes(const Frame& f, const std::vector<std::string>& inputs, const FrameSource& source,
                        int height, int width, float* dst) {
  const std::size_t plane = static_cast<std::size_t>(height) * width;
  for (const auto& modality : inputs) {
    const cv::Mat& raw = modality == "rgb" ? f.rgb : f.lidar.at(modality);
    const cv::Mat norm = source.normalize(modality, raw);
    const int c = data::modality(modality).channels;
    if (norm.type() != CV_MAKETYPE(CV_32F, c) || norm.rows != height || norm.cols != width)
      throw std::runtime_error("frame " + f.id + ": normalised " + modality + " is not " +
                               std::to_string(height) + "x" + std::to_string(width) +
                               " float32 with " + std::to_string(c) + " channel(s)");
    std::vector<cv::Mat> planes;
    cv::split(norm, planes);
    for (const auto& p : planes) {
      cv::Mat view(height, width, CV_32F, dst);
      p.copyTo(view);
      dst += plane;
    }
  }
}

std::vector<float> network_input(const Frame& frame, const DataOptions& options, const FrameSource& source) {
  check_inputs(options.inputs);
  const int channels = input_channels(options.inputs);
  std::vector<float> planes(static_cast<std::size_t>(channels) * options.height * options.width);
  write_input_planes(resize_frame(frame, options.height, options.width), options.inputs, source, options.height,
                     options.width, planes.data());
  return planes;
}

}  // namespace roadfuse::data
