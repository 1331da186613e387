#pragma once
// One U-Net stream (thesis §3.4, Ronneberger et al. 2015), as a module tree named like PyTorch:
//
//   enc.<i>.conv1 [.bn1] .conv2 [.bn2]   i = 0..depth-1, each followed by a 2x2 max-pool
//   bottleneck.conv1 [.bn1] .conv2 [.bn2] (+ dropout)
//   dec.<i>.up .conv1 [.bn1] .conv2 [.bn2] i = 0..depth-1, dec.0 is the deepest (it upsamples
//                                          the bottleneck and takes the skip of enc.<depth-1>)
//
// Widths are base x 2^level: level 0..depth-1 for the encoder, 2^depth at the bottleneck;
// dec.<i> outputs the width of enc.<depth-1-i>. Convs are 3x3 with padding 1 followed by ReLU
// (conv -> BN -> ReLU with batch norm, and then the conv has no bias, as usual in PyTorch U-Nets).
// The stream does not pad: its input H and W must be divisible by 2^depth (FusionModel pads).
// How a decoder's skip is chosen and merged is the model's business (fusion/model.h): the stream
// only encodes and decodes one block at a time.
//
// Given an observed ForwardScope (nn/observer.h) at the stream's path, the forward reports every
// layer it runs under the names above (plus enc.<i>.pool, bottleneck.dropout, dec.<i>.concat)
// and the output of every block (enc.<i> before its pool, bottleneck after its dropout, dec.<i>).
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "nn/layers.h"
#include "nn/module.h"
#include "nn/observer.h"

namespace roadfuse::fusion {

// A module whose children are indexed "0", "1", ... (torch.nn.ModuleList).
template <class M>
class ModuleList : public nn::Module {
 public:
  std::shared_ptr<M> add(std::shared_ptr<M> m) {
    items.push_back(register_module(std::to_string(items.size()), m));
    return m;
  }
  std::size_t size() const { return items.size(); }
  M& operator[](std::size_t i) const { return *items[i]; }
  std::vector<std::shared_ptr<M>> items;
};

// A module whose children have chosen names (torch.nn.ModuleDict), in insertion order.
template <class M>
class ModuleDict : public nn::Module {
 public:
  std::shared_ptr<M> add(const std::string& name, std::shared_ptr<M> m) {
    items.emplace_back(name, register_module(name, m));
    return m;
  }
  std::vector<std::pair<std::string, std::shared_ptr<M>>> items;
};

// The two batch norm layers of one block, "bn1" and "bn2", kept apart from its convs: each of
// several weight-shared streams has its own (fusion/model.h).
class BlockNorms : public nn::Module {
 public:
  explicit BlockNorms(int channels);
  std::shared_ptr<nn::BatchNorm2d> bn1, bn2;
};

// Two 3x3 conv (+ BN) + ReLU; with `upsample_from` > 0 first a 2x2 stride-2 transposed conv
// named "up" from that many channels to `out_channels` (a decoder block). With `first_conv`
// false the block has no conv1 of its own: forward() is given it (the per-stream stems of
// weight-shared streams, fusion/model.h), and in_channels is unused. With batch_norm and
// `own_norms` false the convs have no bias (batch norm follows) but the block has no BN layers:
// forward() is given a stream's (BlockNorms).
class ConvBlock : public nn::Module {
 public:
  ConvBlock(int in_channels, int out_channels, bool batch_norm, nn::Rng& rng,
            int upsample_from = 0, bool first_conv = true, bool own_norms = true);
  // x -> conv1 -> [bn1] -> relu -> conv2 -> [bn2] -> relu; `scope` is the block's. `conv1`
  // stands in for the block's own conv1, which a block built without one needs; `norms` for
  // its bn1 and bn2 (reported under the same names).
  nn::Tensor forward(const nn::Tensor& x, const nn::ForwardScope& scope = {},
                     const nn::Conv2d* conv1 = nullptr, BlockNorms* norms = nullptr);
  // The "up" layer (decoder blocks only).
  nn::Tensor upsample(const nn::Tensor& x, const nn::ForwardScope& scope = {}) const;

  std::shared_ptr<nn::ConvTranspose2d> up;  // null in encoder blocks and the bottleneck
  std::shared_ptr<nn::Conv2d> conv1, conv2;  // conv1 null when built without a first conv
  std::shared_ptr<nn::BatchNorm2d> bn1, bn2;  // null without batch norm
  int in_channels, out_channels;
};

struct StreamOptions {
  int in_channels = 3;
  int depth = 4;
  int base = 16;
  bool batch_norm = false;
  float dropout = 0.0f;
  // Channels of the skip each decoder block concatenates, by decoder index; empty means the
  // usual U-Net (the width of the matching encoder block).
  std::vector<int> skip_channels;
  // false: an encoder only (enc + bottleneck), for a model whose decoder is shared by the
  // streams (attention fusion); upsample() and decode() then throw.
  bool decoder = true;
  // false: enc.0 has no conv1; encode() is given the first conv (the per-stream stem of
  // weight-shared streams whose inputs differ in channels), and in_channels is unused.
  bool first_conv = true;
  // false (with batch_norm): the blocks have no BN layers; encode(), decode() are given a
  // stream's (StreamOwnLayers), as weight-shared streams keep their batch norm per stream.
  bool own_norms = true;
};

// What one of several weight-shared streams keeps for itself (fusion/model.h), under the
// stream's path "streams.<name>": its first conv "stem" when `stem_in_channels` > 0 (Conv2d to
// the width base, no bias with batch norm), and with batch norm the bn1/bn2 of every block of the
// shared stream `shared` (built with own_norms false), under the block's path ("enc.0.bn1",
// "bottleneck.bn2", "dec.1.bn1": the names an unshared stream's layers have).
class StreamOwnLayers : public nn::Module {
 public:
  StreamOwnLayers(const StreamOptions& shared, int stem_in_channels, nn::Rng& rng);
  std::shared_ptr<nn::Conv2d> stem;                 // null without a stem
  std::shared_ptr<ModuleList<BlockNorms>> enc, dec;  // null without batch norm (dec: or decoder)
  std::shared_ptr<BlockNorms> bottleneck;            // null without batch norm
  BlockNorms* enc_norms(int level) const { return enc ? &(*enc)[level] : nullptr; }
  BlockNorms* dec_norms(int block) const { return dec ? &(*dec)[block] : nullptr; }
};

// The decoder blocks of a stream with `options` (dec.0 deepest), the widths of the class comment.
std::shared_ptr<ModuleList<ConvBlock>> make_decoder(const StreamOptions& options, nn::Rng& rng);
// Decoder block `block` on an upsampled map: concatenates [upsampled, skip] along channels and
// runs the two convs. `scope` is the block's ("streams.rgb.dec.0"); `skip_from` the observer's
// note on the skip's origin.
// `norms` stands in for the block's batch norm (a block built with own_norms false).
nn::Tensor decode_block(ConvBlock& block, const nn::Tensor& upsampled, const nn::Tensor& skip,
                        const nn::ForwardScope& scope = {}, std::string_view skip_from = {},
                        BlockNorms* norms = nullptr);

class UNetStream : public nn::Module {
 public:
  UNetStream(const StreamOptions& options, nn::Rng& rng);

  int width(int level) const { return options_.base << level; }
  const StreamOptions& options() const { return options_; }

  // Runs the encoder blocks (their outputs before pooling are the skips, shallowest first)
  // and the bottleneck. `dropout_rng` is used only when training with dropout > 0.
  // `scope` (here and below) is the stream's ("streams.rgb"). `own` is the running stream's own
  // layers (weight-shared streams): its stem stands in for enc.0.conv1 (required when the stream
  // was built without it; reported as enc.0.conv1), its batch norm for the blocks' (required
  // when built with own_norms false).
  struct Encoded {
    std::vector<nn::Tensor> skips;  // skips[level], level 0 = full resolution
    nn::Tensor bottleneck;
  };
  Encoded encode(const nn::Tensor& x, nn::Rng& dropout_rng, const nn::ForwardScope& scope = {},
                 StreamOwnLayers* own = nullptr);
  // Decoder block i in two steps, so that the model can merge the skip in between:
  // upsample() runs the block's "up" layer on `below` (the bottleneck or the block before);
  // decode() concatenates [upsampled, skip] along channels and runs the two convs.
  // `skip_from` is the observer's note on the skip ("streams.adi.enc.3").
  nn::Tensor upsample(int block, const nn::Tensor& below, const nn::ForwardScope& scope = {});
  nn::Tensor decode(int block, const nn::Tensor& upsampled, const nn::Tensor& skip,
                    const nn::ForwardScope& scope = {}, std::string_view skip_from = {},
                    StreamOwnLayers* own = nullptr);

  ModuleList<ConvBlock>& encoder() { return *enc_; }
  ConvBlock& bottleneck() { return *bottleneck_; }
  bool has_decoder() const { return dec_ != nullptr; }
  ModuleList<ConvBlock>& decoder() { return *dec_; }
  const ModuleList<ConvBlock>& encoder() const { return *enc_; }
  const ConvBlock& bottleneck() const { return *bottleneck_; }
  const ModuleList<ConvBlock>& decoder() const { return *dec_; }

 private:
  StreamOptions options_;
  std::shared_ptr<ModuleList<ConvBlock>> enc_, dec_;
  std::shared_ptr<ConvBlock> bottleneck_;
};

}  // namespace roadfuse::fusion
