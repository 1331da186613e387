#pragma once
// A model summary: every layer's output shape, parameter count and multiply-accumulates for one
// image, as the model's own forward reports them (FusionModel::forward with an observer), so a
// topology is described once, by its forward.
//
// MACs count the multiply-accumulates of the convolutions only, as ptflops/thop do for them:
//   conv2d:           out_elems * C_in * k * k
//   conv_transpose2d: in_elems * C_out * k * k
// Bias adds, batch norm, pooling, concat and pad/crop are listed with 0 MACs; ReLUs are not
// listed. With shared weights (model.share_weights) each stream's use of a shared layer is a row
// with its MACs, but the layer's parameters are counted at its first use only, and the notes
// name the weights a row runs ("weights shared.enc.1.conv1, shared by the 2 streams", "counted
// at streams.rgb.enc.1.conv1", or a stream's own stem); with batch norm each stream's batch
// norm rows are its own layers, counted per stream ("this stream's batch norm").
#include <cstdint>
#include <string>
#include <vector>

#include "fusion/model.h"
#include "nn/tensor.h"

namespace roadfuse::fusion {

struct SummaryRow {
  std::string name;   // the module path, "streams.rgb.enc.0.conv1", or an op ("streams.rgb.dec.0.concat")
  std::string type;   // "Conv2d", "ConvTranspose2d", "BatchNorm2d", "MaxPool2d", "Concat", ...
  nn::Shape output;   // [1, C, H, W]
  int64_t params = 0;
  int64_t macs = 0;
  std::string note;   // e.g. "skip from streams.adi.enc.3"
};

struct Summary {
  std::vector<SummaryRow> rows;
  int64_t height = 0, width = 0;               // the input size asked for
  int64_t padded_height = 0, padded_width = 0; // the size the streams run at
  int64_t total_params = 0;     // every parameter once (shared ones at their first use)
  int64_t total_macs = 0;
  bool shared_weights = false;  // model.share_weights
  int64_t shared_params = 0;    // of those, the parameters of "shared" (all streams run them)
  int64_t stem_params = 0;      // and of the per-stream stems
  int64_t stream_norm_params = 0;  // and of the per-stream batch norm layers (with batch norm)
};

// The layers of `model` for one [1, C, height, width] input: runs one forward of zeros, in eval
// mode and without gradients (no weight, statistic or random state changes), and leaves the
// model in the training mode it was in.
Summary summarize(FusionModel& model, int64_t height, int64_t width);

// A fixed-width table with totals ("31,032,321 parameters, 39.17 GMAC per 128x416 image").
std::string format_summary(const Summary& summary);

// 31032321 -> "31,032,321".
std::string with_thousands(int64_t value);

}  // namespace roadfuse::fusion
