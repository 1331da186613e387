#include "fusion/attention.h"

#include <algorithm>
#include <stdexcept>

#include "nn/ops.h"

namespace roadfuse::fusion {

ChannelAttention::ChannelAttention(int channels, int reduction, nn::Rng& rng) {
  const int hidden = std::max(1, channels / std::max(1, reduction));
  fc1 = register_module("fc1", std::make_shared<nn::Conv2d>(channels, hidden, 1, rng));
  fc2 = register_module("fc2", std::make_shared<nn::Conv2d>(hidden, channels, 1, rng));
}

nn::Tensor ChannelAttention::forward(const nn::Tensor& x, const nn::ForwardScope& scope) const {
  nn::Tensor pooled = nn::global_avg_pool2d(x);
  scope.op("pool", "AdaptiveAvgPool2d", pooled);
  nn::Tensor hidden;
  if (scope.pre_activations()) {
    hidden = fc1->forward(pooled);
    scope.conv("fc1", *fc1, hidden);
    hidden = nn::relu(hidden);
  } else {
    hidden = fc1->forward_relu(pooled);
    scope.conv("fc1", *fc1, hidden);
  }
  nn::Tensor logits = fc2->forward(hidden);
  scope.conv("fc2", *fc2, logits);
  nn::Tensor weights = nn::sigmoid(logits);
  nn::Tensor y = nn::mul_broadcast(x, weights);
  scope.op("scale", "Mul", y, "x * sigmoid(fc2)");
  return y;
}

StreamGate::StreamGate(int channels, const AttentionOptions& options, nn::Rng& rng) {
  if (options.channel)
    channel = register_module("channel",
                              std::make_shared<ChannelAttention>(channels, options.reduction, rng));
  if (options.spatial)
    spatial = register_module("spatial", std::make_shared<nn::Conv2d>(channels, 1, 1, rng));
}

AttentionFusion::AttentionFusion(const std::vector<std::string>& streams, int channels,
                                 const AttentionOptions& options, nn::Rng& rng)
    : names_(streams) {
  if (!options.channel && !options.spatial)
    throw std::invalid_argument("AttentionFusion: needs the channel or the spatial gate");
  // The gates sit directly under this module (attention.enc.0.rgb...), as in a ModuleDict.
  for (const auto& name : streams)
    gates_.push_back(register_module(name, std::make_shared<StreamGate>(channels, options, rng)));
}

AttentionFusion::Fused AttentionFusion::forward(const std::vector<nn::Tensor>& maps,
                                                const nn::ForwardScope& scope) const {
  if (maps.size() != names_.size())
    throw std::invalid_argument("AttentionFusion: expected " + std::to_string(names_.size()) +
                                " stream maps, got " + std::to_string(maps.size()));
  std::vector<nn::Tensor> attended;
  std::vector<nn::Tensor> logits;
  for (std::size_t s = 0; s < maps.size(); ++s) {
    const StreamGate& gate = *gates_[s];
    const nn::ForwardScope at = scope.child(names_[s]);
    nn::Tensor a = gate.channel ? gate.channel->forward(maps[s], at.child("channel")) : maps[s];
    if (gate.spatial) {
      logits.push_back(gate.spatial->forward(a));
      at.conv("spatial", *gate.spatial, logits.back());
    }
    attended.push_back(a);
  }
  Fused out;
  if (!logits.empty()) {
    out.weights = nn::softmax_channels(nn::concat(logits, 1));
    scope.op("weights", "Softmax", out.weights, "across the streams, per pixel");
    if (scope) scope.child("weights").output(out.weights);
    for (std::size_t s = 0; s < attended.size(); ++s) {
      const auto channel = static_cast<int64_t>(s);
      nn::Tensor weighted =
          nn::mul_broadcast(attended[s], nn::slice_channels(out.weights, channel, channel + 1));
      out.map = s == 0 ? weighted : nn::add(out.map, weighted);
    }
  } else {
    for (std::size_t s = 0; s < attended.size(); ++s)
      out.map = s == 0 ? attended[s] : nn::add(out.map, attended[s]);
  }
  scope.op("sum", "Add", out.map, logits.empty() ? "sum of the streams" : "gate-weighted sum");
  scope.output(out.map);
  return out;
}

AttentionGates::AttentionGates(const std::vector<std::string>& streams,
                               const std::vector<int>& widths, const AttentionOptions& options,
                               nn::Rng& rng) {
  if (widths.size() < 2) throw std::invalid_argument("AttentionGates: needs depth >= 1");
  enc = register_module("enc", std::make_shared<ModuleList<AttentionFusion>>());
  for (std::size_t level = 0; level + 1 < widths.size(); ++level)
    enc->add(std::make_shared<AttentionFusion>(streams, widths[level], options, rng));
  bottleneck = register_module(
      "bottleneck", std::make_shared<AttentionFusion>(streams, widths.back(), options, rng));
}

}  // namespace roadfuse::fusion
