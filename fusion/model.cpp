#include "fusion/model.h"

#include <stdexcept>

#include "fusion/config.h"

namespace roadfuse::fusion {

using nlohmann::json;

int modality_channels(const std::string& modality) {
  if (modality == "rgb") return 3;
  if (modality == "alt" || modality == "adi" || modality == "depth" || modality == "intensity")
    return 1;
  throw std::runtime_error("unknown modality \"" + modality +
                           "\" (expected rgb, alt, adi, depth or intensity)");
}

FusionPlan plan_from_config(const json& c) {
  FusionPlan plan;
  plan.topology = c.at("model").at("topology").get<std::string>();
  std::vector<std::string> inputs = c.at("data").at("inputs").get<std::vector<std::string>>();
  if (inputs.empty()) throw std::runtime_error("data.inputs: needs at least one modality");

  std::vector<int> begins;
  int channels = 0;
  for (const auto& m : inputs) {
    begins.push_back(channels);
    channels += modality_channels(m);
  }
  const std::string& t = plan.topology;
  if (t == "single" || t == "early") {
    // Fusion at the input: one stream over every channel.
    if (t == "single" && inputs.size() != 1)
      throw std::runtime_error("model.topology: \"single\" takes exactly one input");
    StreamPlan s;
    for (std::size_t i = 0; i < inputs.size(); ++i) s.name += (i ? "_" : "") + inputs[i];
    s.modalities = inputs;
    s.channel_begin = 0;
    s.channel_end = channels;
    s.skip_source = 0;
    plan.streams.push_back(s);
    return plan;
  }
  if (t != "late" && t != "cross" && t != "cross_add")
    throw std::runtime_error("model.topology: unknown topology \"" + t + "\"");
  const int n = static_cast<int>(inputs.size());
  if (n < 2)
    throw std::runtime_error("model.topology: \"" + t + "\" needs at least two inputs");
  std::vector<int> routing;
  const json& r = c.at("model").at("skip_routing");
  bool routed = t != "late";
  for (int s = 0; s < n; ++s) {
    // late: each decoder uses its own encoder; cross: by default the rotation s -> (s+1) mod N.
    int source = !routed ? s : r.empty() ? (s + 1) % n : r.at(s).get<int>();
    if (source < 0 || source >= n)
      throw std::runtime_error("model.skip_routing[" + std::to_string(s) + "]: out of range");
    routing.push_back(source);
  }
  for (int s = 0; s < n; ++s) {
    StreamPlan sp;
    sp.name = inputs[s];
    sp.modalities = {inputs[s]};
    sp.channel_begin = begins[s];
    sp.channel_end = begins[s] + modality_channels(inputs[s]);
    sp.skip_source = routing[s];
    plan.streams.push_back(sp);
  }
  plan.skip_merge = t == "cross_add" ? SkipMerge::Add : SkipMerge::Concat;
  return plan;
}

namespace {
nn::PadMode pad_mode(const std::string& name) {
  if (name == "zeros") return nn::PadMode::Zeros;
  if (name == "replicate") return nn::PadMode::Replicate;
  if (name == "reflect") return nn::PadMode::Reflect;
  throw std::runtime_error("model.padding: unknown mode \"" + name +
                           "\" (expected zeros, replicate or reflect)");
}
}  // namespace

FusionModel::FusionModel(const json& resolved_config)
    : config_(resolved_config), dropout_rng_(0) {
  plan_ = plan_from_config(config_);
  const json& m = config_.at("model");
  modalities_ = config_.at("data").at("inputs").get<std::vector<std::string>>();
  for (const auto& mod : modalities_) input_channels_ += modality_channels(mod);
  depth_ = m.at("depth").get<int>();
  padding_ = pad_mode(m.at("padding").get<std::string>());
  const uint64_t seed = config_.at("train").at("seed").get<uint64_t>();
  nn::Rng init_rng(seed);
  // Dropout masks get their own stream, so enabling dropout never changes the initial weights.
  dropout_rng_.seed_with(seed ^ 0x9E3779B97F4A7C15ull);

  stream_dict_ = register_module("streams", std::make_shared<ModuleDict<UNetStream>>());
  for (const auto& sp : plan_.streams) {
    StreamOptions options;
    options.in_channels = sp.channel_end - sp.channel_begin;
    options.depth = depth_;
    options.base = m.at("base").get<int>();
    options.batch_norm = m.at("batch_norm").get<bool>();
    options.dropout = m.at("dropout").get<float>();
    // Every stream has the same widths, so a routed or added skip has the own skip's channels.
    streams_.push_back(stream_dict_->add(sp.name, std::make_shared<UNetStream>(options, init_rng)));
  }
  const int head_in = static_cast<int>(streams_.size()) * streams_.front()->width(0);
  head_ = register_module("head", std::make_shared<nn::Conv2d>(head_in, 1, 1, init_rng));
}

std::pair<int64_t, int64_t> FusionModel::padded_size(int64_t height, int64_t width) const {
  const int64_t multiple = int64_t{1} << depth_;
  auto up = [&](int64_t v) { return (v + multiple - 1) / multiple * multiple; };
  return {up(height), up(width)};
}

nn::Tensor FusionModel::forward(const nn::Tensor& input) { return run(input, {}); }

nn::Tensor FusionModel::forward(const nn::Tensor& input, nn::ForwardObserver& observer) {
  return run(input, nn::ForwardScope(observer));
}

namespace {
// forward_trace's observer: keeps the output of every block under its path.
class ActivationRecorder final : public nn::ForwardObserver {
 public:
  explicit ActivationRecorder(std::map<std::string, nn::Tensor>& activations)
      : activations_(activations) {}
  void module_output(const std::string& path, const nn::Tensor& output) override {
    activations_[path] = output;
  }

 private:
  std::map<std::string, nn::Tensor>& activations_;
};
}  // namespace

FusionModel::Trace FusionModel::forward_trace(const nn::Tensor& input) {
  Trace trace;
  ActivationRecorder recorder(trace.activations);
  trace.logits = forward(input, recorder);
  trace.activations["logits"] = trace.logits;
  return trace;
}

nn::Tensor FusionModel::run(const nn::Tensor& input, const nn::ForwardScope& scope) {
  if (!input.defined() || input.rank() != 4 || input.size(1) != input_channels_) {
    std::string names;
    for (std::size_t i = 0; i < modalities_.size(); ++i) names += (i ? "+" : "") + modalities_[i];
    throw std::runtime_error("FusionModel: expected input [N, " + std::to_string(input_channels_) +
                             ", H, W] (" + names + "), got " +
                             (input.defined() ? nn::shape_str(input.shape()) : "no tensor"));
  }
  scope.op("input", "Input", input);
  const int64_t height = input.size(2), width = input.size(3);
  auto [padded_h, padded_w] = padded_size(height, width);
  const bool padded = padded_h != height || padded_w != width;
  nn::Tensor x = input;
  if (padded) {
    x = nn::pad2d(input, 0, static_cast<int>(padded_h - height), 0,
                  static_cast<int>(padded_w - width), padding_);
    scope.op("pad", "Pad2d", x, "bottom/right");
  }

  // The observer's paths follow the module tree: "streams.<name>" is stream_dict_'s child.
  const nn::ForwardScope streams = scope.child("streams");
  const std::size_t n = streams_.size();
  std::vector<UNetStream::Encoded> encoded(n);
  for (std::size_t s = 0; s < n; ++s) {
    const StreamPlan& sp = plan_.streams[s];
    const nn::ForwardScope at = streams.child(sp.name);
    const bool all_channels = sp.channel_begin == 0 && sp.channel_end == input_channels_;
    nn::Tensor stream_input =
        all_channels ? x : nn::slice_channels(x, sp.channel_begin, sp.channel_end);
    if (at && !all_channels)
      at.op("input", "Slice", stream_input,
            "channels " + std::to_string(sp.channel_begin) + ".." + std::to_string(sp.channel_end));
    encoded[s] = streams_[s]->encode(stream_input, dropout_rng_, at);
  }

  std::vector<nn::Tensor> last_maps;
  for (std::size_t s = 0; s < n; ++s) {
    const StreamPlan& sp = plan_.streams[s];
    const nn::ForwardScope at = streams.child(sp.name);
    const auto& own = encoded[s].skips;
    const auto& routed = encoded[sp.skip_source].skips;
    nn::Tensor h = encoded[s].bottleneck;
    for (int block = 0; block < depth_; ++block) {
      const int level = depth_ - 1 - block;
      // The skip is merged between the upsampling and the concat (the order a summary lists).
      nn::Tensor upsampled = streams_[s]->upsample(block, h, at);
      std::string from;  // the skip's origin, for the observer only
      if (at)
        from = "streams." + plan_.streams[sp.skip_source].name + ".enc." + std::to_string(level);
      nn::Tensor skip = routed[level];
      if (plan_.skip_merge == SkipMerge::Add) {
        skip = nn::add(own[level], routed[level]);
        if (at) {
          const std::string own_name = at.path() + ".enc." + std::to_string(level);
          at.child("dec").child(block).op("skip_add", "Add", skip, own_name + " + " + from);
          from = "the sum";
        }
      }
      h = streams_[s]->decode(block, upsampled, skip, at, from);
    }
    last_maps.push_back(h);
  }
  nn::Tensor fused = n == 1 ? last_maps.front() : nn::concat(last_maps, 1);
  if (n > 1) scope.op("fuse", "Concat", fused, "last decoder maps");
  nn::Tensor logits = head_->forward(fused);
  scope.conv("head", *head_, logits);
  if (padded) {
    logits = nn::crop2d(logits, 0, 0, static_cast<int>(height), static_cast<int>(width));
    scope.op("crop", "Crop2d", logits);
  }
  return logits;
}

}  // namespace roadfuse::fusion
