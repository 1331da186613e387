#pragma once
// FusionModel: every topology (single, early, late, cross, cross_add, attention) from one builder.
//
// A topology is a FusionPlan, a description rather than a class:
//   - which streams exist and which input channels each reads;
//   - for each stream, which stream's encoder provides the skips of its decoder
//     (its own, or another one: cross fusion) and how the skip is merged
//     (concatenated as is, or added to the stream's own skip first: cross_add);
//   - the fusion point of the outputs: the last decoder maps of all streams are concatenated
//     and a 1x1 conv ("head") maps them to one logit.
// Early fusion is one stream over all input channels (fusion at the input). Attention fusion
// (fusion/attention.h) has one encoder per input, fuses them by learned gates at every skip
// level and the bottleneck, and decodes the fused maps with one shared decoder ("dec").
//
// Siamese streams (model.share_weights, multi-stream topologies only): every stream runs one
// U-Net's convolutions and transposed convolutions, the module "shared" (its enc, bottleneck and,
// except for attention, dec), so a shared weight's gradient is the sum over the streams that use
// it. When the streams' inputs differ in channels (rgb 3, adi 1), each stream keeps its own first
// conv, "streams.<name>.stem" (in place of enc.0.conv1, to the shared width base), and "shared"
// has no enc.0.conv1; when they agree (adi, alt), that conv is shared too. With batch norm each
// stream keeps its own batch norm layers ("domain-specific batch norm"), "streams.<name>.enc.0.bn1"
// and so on, where an unshared stream has them, and "shared" has none: the inputs of different
// sensors have different feature statistics, and one set of running statistics updated by every
// stream would fit none of them at evaluation. Everything else (the gates of attention fusion,
// its decoder "dec" with its batch norm, the head) is as without sharing. The forward still runs
// and reports each stream under "streams.<name>...", which weights_of() maps to the module
// holding the weights.
//
// Inputs whose H or W is not divisible by 2^depth are padded at the bottom/right (model.padding:
// zeros, replicate or reflect) before the streams and the logits are cropped back, so a
// 125x414 frame runs at 128x416 and returns 125x414 logits.
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "fusion/attention.h"
#include "fusion/unet.h"
#include "nn/module.h"
#include "nn/observer.h"
#include "nn/ops.h"
#include "nn/conv_algorithm.h"
#include "nn/precision.h"
#include "nn/rng.h"

namespace roadfuse::fusion {

// The model section of a run config (model.*), plus the two keys of other sections a model is
// built from. train/core/config.h fills it from the JSON; the defaults are the schema's.
struct ModelOptions {
  std::string topology = "early";             // one of topology_names()
  std::vector<std::string> inputs = {"rgb"};  // data.inputs: rows of data/modality.h, channel order
  int depth = 4;                              // encoder blocks (2^depth divides the padded size)
  int base = 16;                              // channels of the first block; x2 per level
  bool batch_norm = false;
  // Data-parallel training (mpirun -np N roadfuse train): batch norm normalises with the mean and
  // variance of the whole global batch, summed over the ranks, instead of each rank's shard. The
  // model itself is the same; the trainer installs the sum (nn/replica_sum.h). No effect alone.
  bool sync_bn = false;
  double dropout = 0.0;                       // at the bottleneck
  nn::PadMode padding = nn::PadMode::Replicate;  // of the input up to a multiple of 2^depth
  std::vector<int> skip_routing;  // cross/cross_add: skip source of each stream; [] = s -> s+1 mod N
  // Siamese streams: one set of stream weights for all streams (late, cross, cross_add,
  // attention), per-stream stems when the inputs differ in channels; see the comment above.
  bool share_weights = false;
  AttentionOptions attention;     // model.attention, for the "attention" topology
  uint64_t seed = 0;              // train.seed: initialises the weights (and the dropout stream)
  // train.precision: the arithmetic of the convs of every forward (and of their backward),
  // nn/precision.h. The weights are fp32 either way.
  nn::Precision precision = nn::Precision::fp32;
  // train.conv_algorithm: the algorithm of the fp32 3x3 stride-1 convs (nn/conv_algorithm.h).
  nn::ConvAlgorithm conv_algorithm = nn::ConvAlgorithm::direct;
};

// "single", "early", "late", "cross", "cross_add", "attention".
const std::vector<std::string>& topology_names();
// model.padding: "zeros", "replicate", "reflect" and the mode each names (throws on another).
const std::vector<std::string>& padding_names();
nn::PadMode padding_mode(const std::string& name);

// The rules between keys that the schema's per-key types and ranges cannot express: inputs for
// the topology, skip_routing, share_weights, the bottleneck width. Errors start with the key
// ("model.topology: \"single\" takes exactly one input, ...").
void check_model_options(const ModelOptions& options);

// Throws "train.precision: \"bf16\": <why>" when options.precision is bf16 and this build or CPU
// has no bf16 kernels (nn::bf16_supported). The FusionModel constructor calls it; a config alone
// stays valid anywhere, so a bf16 checkpoint can still be read, or run with train.precision fp32.
void check_precision_supported(const ModelOptions& options);

enum class SkipMerge {
  Concat,  // the decoder concatenates the skip of stream skip_source[s] (its own in a plain U-Net)
  Add,     // the decoder concatenates own skip + skip of stream skip_source[s]
};

struct StreamPlan {
  std::string name;                     // "rgb", or "rgb_adi" for an early-fusion stream
  std::vector<std::string> modalities;  // the inputs it reads
  int channel_begin = 0, channel_end = 0;  // its slice of the model input's channels
  int skip_source = 0;                  // stream whose encoder feeds this decoder's skips
};

struct FusionPlan {
  std::string topology;
  std::vector<StreamPlan> streams;
  SkipMerge skip_merge = SkipMerge::Concat;
  bool shared = false;  // model.share_weights: the streams run the weights of "shared"
  bool stems = false;   // shared, and the streams' inputs differ in channels: per-stream stems
  bool stream_norms = false;  // shared with batch norm: per-stream batch norm layers
};

// The plan of `options` (check_model_options first).
FusionPlan plan_from_options(const ModelOptions& options);

class FusionModel : public nn::Module {
 public:
  // Initialisation uses options.seed, so the same options give the same weights.
  explicit FusionModel(const ModelOptions& options);

  // input [N, input_channels(), H, W], channels = data.inputs in order; returns logits [N,1,H,W].
  nn::Tensor forward(const nn::Tensor& input);
  // The same forward (same values), reporting every layer it runs, in order, to `observer`
  // (nn/observer.h; fusion/summary.h builds the model summary from it): "input", "pad",
  // "streams.<name>.input" (the channel slice), the layers of each stream (fusion/unet.h) with
  // "streams.<name>.dec.<i>.skip_add" for cross_add, "attention.enc.<i>...", "dec.<i>..." for
  // attention, "fuse", "head" and "crop"; and the outputs
  // of the blocks, the maps forward_trace keeps.
  nn::Tensor forward(const nn::Tensor& input, nn::ForwardObserver& observer);

  // The forward pass keeping the intermediate maps, keyed "streams.<name>.enc.<i>",
  // "streams.<name>.bottleneck", "streams.<name>.dec.<i>" (at the padded size) and "logits";
  // for attention also "attention.enc.<i>" and "attention.bottleneck" (the fused maps),
  // "attention.enc.<i>.weights" (the spatial gate, [N, streams, H, W]) and "dec.<i>".
  struct Trace {
    nn::Tensor logits;
    std::map<std::string, nn::Tensor> activations;
  };
  Trace forward_trace(const nn::Tensor& input);

  int input_channels() const { return input_channels_; }
  std::vector<std::string> modalities() const { return modalities_; }
  const FusionPlan& plan() const { return plan_; }
  int depth() const { return depth_; }
  nn::PadMode padding() const { return padding_; }
  // The size the streams run at for an input of height x width (next multiples of 2^depth).
  std::pair<int64_t, int64_t> padded_size(int64_t height, int64_t width) const;

  // One per plan stream; with shared weights every entry is the same UNetStream ("shared").
  const std::vector<std::shared_ptr<UNetStream>>& streams() const { return streams_; }
  // Stream s's own first conv (shared weights with stems), or null.
  const nn::Conv2d* stem(std::size_t s) const {
    return own_.empty() ? nullptr : own_[s]->stem.get();
  }
  // The module path of the weights a layer reported at `layer_path` runs: the path itself,
  // except with shared weights, where "streams.<name>.<rest>" is "shared.<rest>" (but a batch
  // norm layer's, "streams.<name>...bn1", is the stream's own) and, with stems,
  // "streams.<name>.enc.0.conv1" is "streams.<name>.stem".
  std::string weights_of(const std::string& layer_path) const;
  // The gates and the shared decoder of the attention topology (null otherwise).
  const AttentionGates* attention() const { return attention_.get(); }
  const nn::Conv2d& head() const { return *head_; }
  nn::Conv2d& head() { return *head_; }
  const ModelOptions& options() const { return options_; }
  // The conv arithmetic of every later forward (options().precision); bf16 where this build or
  // CPU has no bf16 kernels throws as the constructor does (check_precision_supported).
  void set_precision(nn::Precision precision);
  // The dropout stream (checkpointed so a resumed run draws the same masks).
  nn::Rng& dropout_rng() { return dropout_rng_; }
  const nn::Rng& dropout_rng() const { return dropout_rng_; }

 private:
  nn::Tensor run(const nn::Tensor& input, const nn::ForwardScope& scope);
  StreamOwnLayers* own_layers(std::size_t s) const { return own_.empty() ? nullptr : own_[s].get(); }

  ModelOptions options_;
  FusionPlan plan_;
  std::vector<std::string> modalities_;
  int input_channels_ = 0;
  int depth_ = 4;
  nn::PadMode padding_ = nn::PadMode::Replicate;
  std::shared_ptr<ModuleDict<UNetStream>> stream_dict_;  // unshared streams
  // Shared weights: each stream's stem and batch norm (none without stems and batch norm).
  std::shared_ptr<ModuleDict<StreamOwnLayers>> own_dict_;
  std::vector<std::shared_ptr<UNetStream>> streams_;
  std::vector<std::shared_ptr<StreamOwnLayers>> own_;  // shared weights with stems or batch norm
  std::shared_ptr<AttentionGates> attention_;         // attention topology only
  std::shared_ptr<ModuleList<ConvBlock>> decoder_;   // attention topology only: the shared "dec"
  std::shared_ptr<nn::Conv2d> head_;
  nn::Rng dropout_rng_;
};

}  // namespace roadfuse::fusion
