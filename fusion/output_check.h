#pragma once
// Whether a model's output on a frame is one a working network gives. A checkpoint whose values
// are finite but impossible (weights of 3e38, a hand-edited statistic) makes NaN or inf inside
// the network that a ReLU turns back into 0, so every pixel gets the head's bias: a constant
// probability map, scored and written with exit 0. eval and predict call this on every batch.
#include <string>
#include <vector>

#include "fusion/model.h"
#include "nn/tensor.h"

namespace roadfuse::fusion {

// `input` [N, C, H, W] and `logits` [N, 1, H', W'] = model.forward(input); frames[k] names
// sample k in messages. Looks closer at a frame whose logits hold a NaN or an infinity, or are
// one value over the whole frame while every input modality of the model varies over it (a
// frame with image and LiDAR content; a frame with a blank or missing sensor is not judged): a
// second, checking forward of that frame (convs unfused, so a NaN a ReLU hides is seen) finds
// the first layer whose output is not finite. Throws std::runtime_error naming the frame and that
// layer when there is one or the logits are not finite. Constant logits with every layer finite
// come from a model whose ReLUs are all dead (a degenerate model, e.g. a tiny one after an
// epoch): a warning on std::cerr naming the frame, not an error.
void check_frame_logits(FusionModel& model, const nn::Tensor& input, const nn::Tensor& logits,
                        const std::vector<std::string>& frames);

// The first layer (in forward order) whose output on `input` holds a NaN or an infinity, as
// "streams.rgb.enc.0.conv1 (Conv2d): +inf at index 12"; "" when there is none.
std::string first_non_finite_layer(FusionModel& model, const nn::Tensor& input);

}  // namespace roadfuse::fusion
