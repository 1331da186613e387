#pragma once
// Attention-gated fusion (model.topology "attention"): one encoder per input, and at every skip
// level and the bottleneck the streams' maps are fused by learned gates into one map that a
// single shared decoder reads.
//
// Per stream s at one level, with x_s its [N, C, H, W] map:
//   channel attention (squeeze-and-excitation): a_s = x_s * sigmoid(fc2(relu(fc1(avgpool(x_s)))))
//     fc1: 1x1 conv C -> max(1, C / reduction), fc2: 1x1 conv back to C, both with bias;
//     without it a_s = x_s.
//   spatial gate: one logit map per stream, l_s = spatial(a_s) (1x1 conv C -> 1, with bias), and
//     the weights w = softmax over the streams of [l_0, ..., l_{S-1}] at every pixel;
//     the fused map is sum_s w_s * a_s. Without it the fused map is sum_s a_s.
// Names follow the module tree (state_dict keys): attention.enc.<level>.<stream>.channel.fc1,
// .channel.fc2, .spatial; attention.bottleneck.<stream>...
#include <memory>
#include <string>
#include <vector>

#include "fusion/unet.h"
#include "nn/layers.h"
#include "nn/module.h"
#include "nn/observer.h"

namespace roadfuse::fusion {

// model.attention
struct AttentionOptions {
  bool channel = true;   // squeeze-and-excitation per stream
  bool spatial = true;   // a softmax gate across the streams at every pixel
  int reduction = 4;     // of the squeeze-and-excitation bottleneck (C -> C / reduction)
};

class ChannelAttention : public nn::Module {
 public:
  ChannelAttention(int channels, int reduction, nn::Rng& rng);
  // x * sigmoid(fc2(relu(fc1(avgpool(x))))); `scope` is the module's.
  nn::Tensor forward(const nn::Tensor& x, const nn::ForwardScope& scope = {}) const;
  std::shared_ptr<nn::Conv2d> fc1, fc2;
};

// One stream's gates at one level.
class StreamGate : public nn::Module {
 public:
  StreamGate(int channels, const AttentionOptions& options, nn::Rng& rng);
  std::shared_ptr<ChannelAttention> channel;  // null without channel attention
  std::shared_ptr<nn::Conv2d> spatial;        // null without the spatial gate
};

// The fusion of S streams at one level.
class AttentionFusion : public nn::Module {
 public:
  AttentionFusion(const std::vector<std::string>& streams, int channels,
                  const AttentionOptions& options, nn::Rng& rng);
  struct Fused {
    nn::Tensor map;      // [N, C, H, W]
    nn::Tensor weights;  // [N, S, H, W], the spatial gate (undefined without it)
  };
  // maps[s] of stream s, in the order of the constructor's names. Reports "<stream>.channel",
  // "<stream>.spatial", "weights" (Softmax) and "sum" to `scope`, and the weights as the output
  // "<scope>.weights" (FusionModel::forward_trace keeps them: `roadfuse eval` draws them).
  Fused forward(const std::vector<nn::Tensor>& maps, const nn::ForwardScope& scope = {}) const;

 private:
  std::vector<std::string> names_;
  std::vector<std::shared_ptr<StreamGate>> gates_;
};

// attention.enc.<level> and attention.bottleneck.
class AttentionGates : public nn::Module {
 public:
  // widths[level] for level 0..depth-1, then the bottleneck's width.
  AttentionGates(const std::vector<std::string>& streams, const std::vector<int>& widths,
                 const AttentionOptions& options, nn::Rng& rng);
  std::shared_ptr<ModuleList<AttentionFusion>> enc;
  std::shared_ptr<AttentionFusion> bottleneck;
};

}  // namespace roadfuse::fusion
