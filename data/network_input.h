#pragma once
// A frame as the network reads it: resized to the network's size and normalised per modality,
// C x H x W float32 planes in data.inputs order. The cache stores its samples this way
// (data/cache.h), and applying a trained model to new frames (roadfuse predict, the robustness
// benchmark) makes the same planes from a frame read now, so both give the same bytes.
#include <string>
#include <vector>

#include "data/frame.h"
#include "data/frame_source.h"
#include "data/options.h"

namespace roadfuse::data {

// `frame` at height x width: the image by area averaging, masks by the pixel nearest each target
// pixel's centre, LiDAR maps by area averaging when shrinking (bilinear when enlarging).
Frame resize_frame(const Frame& frame, int height, int width);

// The normalised planes of a frame already at height x width (resize_frame), written to
// `planes` (channels x height x width floats, data.inputs order). Throws naming the frame and
// modality when source.normalize returns another size or type.
void write_input_planes(const Frame& frame, const std::vector<std::string>& inputs, const FrameSource& source,
                        int height, int width, float* planes);

// The network input of one full-resolution frame exactly as the cache stores an original sample
// (resized, normalised with source.normalize, no augmentation).
std::vector<float> network_input(const Frame& frame, const DataOptions& options, const FrameSource& source);

}  // namespace roadfuse::data
