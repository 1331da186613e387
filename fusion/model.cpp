#include "fusion/model.h"

#include <algorithm>
#include <stdexcept>

#include "data/modality.h"

namespace roadfuse::fusion {

namespace {

std::string quoted_list(const std::vector<std::string>& items) {
  std::string out;
  for (const auto& s : items) out += (out.empty() ? "\"" : ", \"") + s + "\"";
  return out;
}

bool multi_stream(const std::string& topology) {
  return topology == "late" || topology == "cross" || topology == "cross_add" ||
         topology == "attention";
}

bool routed(const std::string& topology) { return topology == "cross" || topology == "cross_add"; }

}  // namespace

const std::vector<std::string>& topology_names() {
  static const std::vector<std::string> names = {"single", "early", "late", "cross", "cross_add",
                                                    "attention"};
  return names;
}

const std::vector<std::string>& padding_names() {
  static const std::vector<std::string> names = {"zeros", "replicate", "reflect"};
  return names;
}

nn::PadMode padding_mode(const std::string& name) {
  if (name == "zeros") return nn::PadMode::Zeros;
  if (name == "replicate") return nn::PadMode::Replicate;
  if (name == "reflect") return nn::PadMode::Reflect;
  throw std::runtime_error("model.padding: unknown mode \"" + name + "\" (expected one of " +
                           quoted_list(padding_names()) + ")");
}

void check_model_options(const ModelOptions& o) {
  auto fail = [](const std::string& msg) { throw std::runtime_error(msg); };
  data::check_inputs(o.inputs);
  const std::string& topology = o.topology;
  if (std::find(topology_names().begin(), topology_names().end(), topology) == topology_names().end())
    fail("model.topology: unknown topology \"" + topology + "\" (expected one of " +
         quoted_list(topology_names()) + ")");
  const int n = static_cast<int>(o.inputs.size());
  if (topology == "single" && n != 1)
    fail("model.topology: \"single\" takes exactly one input, data.inputs has " +
         std::to_string(n) + " (" + quoted_list(o.inputs) +
         "); use \"early\" to stack several modalities into one stream");
  if (multi_stream(topology) && n < 2)
    fail("model.topology: \"" + topology + "\" fuses one stream per input and needs at least two, "
         "data.inputs has " + std::to_string(n) + " (" + quoted_list(o.inputs) + ")");
  const std::vector<int>& routing = o.skip_routing;
  if (!routing.empty()) {
    if (!routed(topology))
      fail("model.skip_routing: only used by the \"cross\" and \"cross_add\" topologies, not \"" +
           topology + "\" (leave it [])");
    if (static_cast<int>(routing.size()) != n)
      fail("model.skip_routing: expected " + std::to_string(n) + " entries (one per input), got " +
           std::to_string(routing.size()));
    for (std::size_t i = 0; i < routing.size(); ++i)
      if (routing[i] < 0 || routing[i] >= n)
        fail("model.skip_routing[" + std::to_string(i) + "]: stream index must be in [0, " +
             std::to_string(n - 1) + "], got " + std::to_string(routing[i]));
  }
  if (o.share_weights && !multi_stream(topology))
    fail("model.share_weights: ties the weights of several streams, but \"" + topology +
         "\" has one stream; use it with \"late\", \"cross\", \"cross_add\" or \"attention\" "
         "(or set it false)");
  if (topology == "attention") {
    if (!o.attention.channel && !o.attention.spatial)
      fail("model.attention: \"channel\" and \"spatial\" are both false; the attention topology "
           "needs at least one gate (or use \"late\" for ungated streams)");
    if (o.attention.reduction < 1)
      fail("model.attention.reduction: expected >= 1, got " + std::to_string(o.attention.reduction));
  }
  if (o.depth < 1 || o.base < 1)
    fail("model.depth/model.base: expected positive values, got " + std::to_string(o.depth) + " and " +
         std::to_string(o.base));
  if (int64_t{o.base} << o.depth > 8192)
    fail("model.base: " + std::to_string(o.base) + " x 2^" + std::to_string(o.depth) +
         " channels at the bottleneck is too wide (at most 8192)");
}

FusionPlan plan_from_options(const ModelOptions& options) {
  check_model_options(options);
  FusionPlan plan;
  plan.topology = options.topology;
  const std::vector<std::string>& inputs = options.inputs;
  std::vector<int> begins;
  int channels = 0;
  for (const auto& m : inputs) {
    begins.push_back(channels);
    channels += data::modality(m).channels;
  }
  if (!multi_stream(plan.topology)) {
    // Fusion at the input (single, early): one stream over every channel.
    StreamPlan s;
    for (std::size_t i = 0; i < inputs.size(); ++i) s.name += (i ? "_" : "") + inputs[i];
    s.modalities = inputs;
    s.channel_begin = 0;
    s.channel_end = channels;
    s.skip_source = 0;
    plan.streams.push_back(s);
    return plan;
  }
  const int n = static_cast<int>(inputs.size());
  for (int s = 0; s < n; ++s) {
    StreamPlan sp;
    sp.name = inputs[s];
    sp.modalities = {inputs[s]};
    sp.channel_begin = begins[s];
    sp.channel_end = begins[s] + data::modality(inputs[s]).channels;
    // late: each decoder uses its own encoder; cross: by default the rotation s -> (s+1) mod N.
    sp.skip_source = !routed(plan.topology)       ? s
                     : options.skip_routing.empty() ? (s + 1) % n
                                                    : options.skip_routing[s];
    plan.streams.push_back(sp);
  }
  plan.skip_merge = plan.topology == "cross_add" ? SkipMerge::Add : SkipMerge::Concat;
  plan.shared = options.share_weights;
  for (const auto& sp : plan.streams)
    if (sp.channel_end - sp.channel_begin !=
        plan.streams.front().channel_end - plan.streams.front().channel_begin)
      plan.stems = plan.shared;
  plan.stream_norms = plan.shared && options.batch_norm;
  return plan;
}

void check_precision_supported(const ModelOptions& options) {
  if (options.precision == nn::Precision::bf16 && !nn::bf16_supported())
    throw std::runtime_error("train.precision: \"bf16\": " + nn::bf16_unsupported_reason());
}

FusionModel::FusionModel(const ModelOptions& options) : options_(options), dropout_rng_(0) {
  check_precision_supported(options_);
  plan_ = plan_from_options(options_);
  modalities_ = options_.inputs;
  input_channels_ = data::input_channels(modalities_);
  depth_ = options_.depth;
  padding_ = options_.padding;
  const uint64_t seed = options_.seed;
  nn::Rng init_rng(seed);
  // Dropout masks get their own stream, so enabling dropout never changes the initial weights.
  dropout_rng_.seed_with(seed ^ 0x9E3779B97F4A7C15ull);

  const bool attention = plan_.topology == "attention";
  StreamOptions stream;
  stream.depth = depth_;
  stream.base = options_.base;
  stream.batch_norm = options_.batch_norm;
  stream.dropout = static_cast<float>(options_.dropout);
  stream.decoder = !attention;
  if (!plan_.shared) {
    stream_dict_ = register_module("streams", std::make_shared<ModuleDict<UNetStream>>());
    for (const auto& sp : plan_.streams) {
      stream.in_channels = sp.channel_end - sp.channel_begin;
      // Every stream has the same widths, so a routed or added skip has the own skip's channels.
      streams_.push_back(stream_dict_->add(sp.name, std::make_shared<UNetStream>(stream, init_rng)));
    }
  } else {
    // Initialised in this order: the stems (stream order), then the shared stream (the batch
    // norm layers draw nothing).
    const StreamPlan& first = plan_.streams.front();
    stream.in_channels = first.channel_end - first.channel_begin;
    stream.first_conv = !plan_.stems;
    stream.own_norms = !plan_.stream_norms;
    own_dict_ = register_module("streams", std::make_shared<ModuleDict<StreamOwnLayers>>());
    if (plan_.stems || plan_.stream_norms)
      for (const auto& sp : plan_.streams)
        own_.push_back(own_dict_->add(
            sp.name, std::make_shared<StreamOwnLayers>(
                         stream, plan_.stems ? sp.channel_end - sp.channel_begin : 0, init_rng)));
    auto shared = register_module("shared", std::make_shared<UNetStream>(stream, init_rng));
    streams_.assign(plan_.streams.size(), shared);
    // The attention decoder below reads the fused maps: one, with its own first conv and batch norm.
    stream.first_conv = true;
    stream.own_norms = true;
  }
  int head_in = static_cast<int>(streams_.size()) * streams_.front()->width(0);
  if (attention) {
    std::vector<std::string> names;
    for (const auto& sp : plan_.streams) names.push_back(sp.name);
    std::vector<int> widths;
    for (int level = 0; level <= depth_; ++level) widths.push_back(streams_.front()->width(level));
    attention_ = register_module(
        "attention", std::make_shared<AttentionGates>(names, widths, options_.attention, init_rng));
    decoder_ = register_module("dec", make_decoder(stream, init_rng));
    head_in = streams_.front()->width(0);
  }
  head_ = register_module("head", std::make_shared<nn::Conv2d>(head_in, 1, 1, init_rng));
}

std::string FusionModel::weights_of(const std::string& layer_path) const {
  if (!plan_.shared) return layer_path;
  for (const auto& sp : plan_.streams) {
    const std::string prefix = "streams." + sp.name + ".";
    if (layer_path.rfind(prefix, 0) != 0) continue;
    const std::string rest = layer_path.substr(prefix.size());
    if (rest == "input") return layer_path;  // the channel slice, no weights
    if (plan_.stems && rest == "enc.0.conv1") return prefix + "stem";
    const auto ends_with = [&](const char* tail) {
      const std::string t = tail;
      return rest.size() >= t.size() && rest.compare(rest.size() - t.size(), t.size(), t) == 0;
    };
    if (plan_.stream_norms && (ends_with(".bn1") || ends_with(".bn2"))) return layer_path;
    return "shared." + rest;
  }
  return layer_path;
}

std::pair<int64_t, int64_t> FusionModel::padded_size(int64_t height, int64_t width) const {
  const int64_t multiple = int64_t{1} << depth_;
  auto up = [&](int64_t v) { return (v + multiple - 1) / multiple * multiple; };
  return {up(height), up(width)};
}

void FusionModel::set_precision(nn::Precision precision) {
  ModelOptions changed = options_;
  changed.precision = precision;
  check_precision_supported(changed);
  options_.precision = precision;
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
  const nn::PrecisionGuard precision(options_.precision);
  const nn::ConvAlgorithmGuard algorithm(options_.conv_algorithm);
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
    encoded[s] = streams_[s]->encode(stream_input, dropout_rng_, at, own_layers(s));
  }

  std::vector<nn::Tensor> last_maps;
  if (attention_) {
    // The gates fuse the streams' skips and bottlenecks; one shared decoder reads the fused maps.
    const nn::ForwardScope gates = scope.child("attention");
    std::vector<nn::Tensor> fused_skips;
    for (int level = 0; level < depth_; ++level) {
      std::vector<nn::Tensor> maps;
      for (std::size_t s = 0; s < n; ++s) maps.push_back(encoded[s].skips[level]);
      fused_skips.push_back(
          (*attention_->enc)[level].forward(maps, gates.child("enc").child(level)).map);
    }
    std::vector<nn::Tensor> bottlenecks;
    for (std::size_t s = 0; s < n; ++s) bottlenecks.push_back(encoded[s].bottleneck);
    nn::Tensor h = attention_->bottleneck->forward(bottlenecks, gates.child("bottleneck")).map;
    const nn::ForwardScope dec = scope.child("dec");
    for (int block = 0; block < depth_; ++block) {
      const int level = depth_ - 1 - block;
      ConvBlock& decoder_block = (*decoder_)[block];
      const nn::ForwardScope at = dec.child(block);
      nn::Tensor upsampled = decoder_block.upsample(h, at);
      std::string from;
      if (at) from = "attention.enc." + std::to_string(level);
      h = decode_block(decoder_block, upsampled, fused_skips[level], at, from);
    }
    last_maps.push_back(h);
  }
  for (std::size_t s = 0; s < n && !attention_; ++s) {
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
      h = streams_[s]->decode(block, upsampled, skip, at, from, own_layers(s));
    }
    last_maps.push_back(h);
  }
  nn::Tensor fused = last_maps.size() == 1 ? last_maps.front() : nn::concat(last_maps, 1);
  if (last_maps.size() > 1) scope.op("fuse", "Concat", fused, "last decoder maps");
  nn::Tensor logits = head_->forward(fused);
  scope.conv("head", *head_, logits);
  if (padded) {
    logits = nn::crop2d(logits, 0, 0, static_cast<int>(height), static_cast<int>(width));
    scope.op("crop", "Crop2d", logits);
  }
  return logits;
}

}  // namespace roadfuse::fusion
