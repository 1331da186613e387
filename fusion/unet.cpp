#include "fusion/unet.h"

#include <stdexcept>
#include <string>

#include "nn/ops.h"

namespace roadfuse::fusion {

BlockNorms::BlockNorms(int channels) {
  bn1 = register_module("bn1", std::make_shared<nn::BatchNorm2d>(channels));
  bn2 = register_module("bn2", std::make_shared<nn::BatchNorm2d>(channels));
}

ConvBlock::ConvBlock(int in, int out, bool batch_norm, nn::Rng& rng, int upsample_from,
                     bool first_conv, bool own_norms)
    : in_channels(in), out_channels(out) {
  nn::Conv2dOptions same;
  same.padding = 1;
  if (upsample_from > 0) {
    nn::ConvTranspose2dOptions double_size;
    double_size.stride = 2;
    up = register_module("up",
                         std::make_shared<nn::ConvTranspose2d>(upsample_from, out, 2, rng, double_size));
  }
  // A bias before batch norm is redundant (BN subtracts the mean), so it is dropped then.
  if (first_conv)
    conv1 = register_module("conv1", std::make_shared<nn::Conv2d>(in, out, 3, rng, same, !batch_norm));
  if (batch_norm && own_norms) bn1 = register_module("bn1", std::make_shared<nn::BatchNorm2d>(out));
  conv2 = register_module("conv2", std::make_shared<nn::Conv2d>(out, out, 3, rng, same, !batch_norm));
  if (batch_norm && own_norms) bn2 = register_module("bn2", std::make_shared<nn::BatchNorm2d>(out));
}

namespace {

// conv -> [bn] -> relu. Without batch norm the conv + ReLU is one fused op, which keeps no
// pre-activation map (unless the observer asks for it: nn::ForwardObserver::wants_pre_activations).
nn::Tensor conv_bn_relu(const nn::Conv2d& conv, nn::BatchNorm2d* bn, const nn::Tensor& x,
                        const nn::ForwardScope& scope, std::string_view conv_name,
                        std::string_view bn_name) {
  if (!bn && !scope.pre_activations()) {
    nn::Tensor y = conv.forward_relu(x);
    scope.conv(conv_name, conv, y);
    return y;
  }
  nn::Tensor c = conv.forward(x);
  scope.conv(conv_name, conv, c);
  if (!bn) return nn::relu(c);
  nn::Tensor normalized = bn->forward(c);
  scope.batch_norm(bn_name, *bn, normalized);
  return nn::relu(normalized);
}

}  // namespace

nn::Tensor ConvBlock::forward(const nn::Tensor& x, const nn::ForwardScope& scope,
                              const nn::Conv2d* first, BlockNorms* norms) {
  if (!first) first = conv1.get();
  if (!first) throw std::logic_error("ConvBlock::forward: a block without conv1 needs one given");
  nn::BatchNorm2d* norm1 = norms ? norms->bn1.get() : bn1.get();
  nn::BatchNorm2d* norm2 = norms ? norms->bn2.get() : bn2.get();
  nn::Tensor h = conv_bn_relu(*first, norm1, x, scope, "conv1", "bn1");
  return conv_bn_relu(*conv2, norm2, h, scope, "conv2", "bn2");
}

nn::Tensor ConvBlock::upsample(const nn::Tensor& x, const nn::ForwardScope& scope) const {
  if (!up) throw std::logic_error("ConvBlock::upsample on a block without an up layer");
  nn::Tensor y = up->forward(x);
  scope.conv_transpose("up", *up, x, y);
  return y;
}

UNetStream::UNetStream(const StreamOptions& options, nn::Rng& rng) : options_(options) {
  if (options.depth < 1) throw std::invalid_argument("UNetStream: depth must be >= 1");
  if (options.base < 1) throw std::invalid_argument("UNetStream: base must be >= 1");
  if (!options.skip_channels.empty() &&
      static_cast<int>(options.skip_channels.size()) != options.depth)
    throw std::invalid_argument("UNetStream: skip_channels needs one entry per decoder block");
  const int depth = options.depth;
  // Registration order = state_dict order: enc, bottleneck, dec (as a PyTorch module would be).
  enc_ = register_module("enc", std::make_shared<ModuleList<ConvBlock>>());
  int in = options.in_channels;
  for (int level = 0; level < depth; ++level) {
    enc_->add(std::make_shared<ConvBlock>(in, width(level), options.batch_norm, rng, 0,
                                          level > 0 || options.first_conv, options.own_norms));
    in = width(level);
  }
  bottleneck_ = register_module(
      "bottleneck", std::make_shared<ConvBlock>(in, width(depth), options.batch_norm, rng, 0, true,
                                                options.own_norms));
  if (options.decoder) dec_ = register_module("dec", make_decoder(options, rng));
}

std::shared_ptr<ModuleList<ConvBlock>> make_decoder(const StreamOptions& options, nn::Rng& rng) {
  auto dec = std::make_shared<ModuleList<ConvBlock>>();
  auto width = [&](int level) { return options.base << level; };
  const int depth = options.depth;
  int below = width(depth);
  for (int block = 0; block < depth; ++block) {
    int level = depth - 1 - block;
    int skip = options.skip_channels.empty() ? width(level) : options.skip_channels[block];
    dec->add(std::make_shared<ConvBlock>(width(level) + skip, width(level), options.batch_norm,
                                         rng, below, true, options.own_norms));
    below = width(level);
  }
  return dec;
}

StreamOwnLayers::StreamOwnLayers(const StreamOptions& shared, int stem_in_channels, nn::Rng& rng) {
  if (stem_in_channels > 0) {
    nn::Conv2dOptions same;
    same.padding = 1;
    stem = register_module("stem", std::make_shared<nn::Conv2d>(stem_in_channels, shared.base, 3, rng,
                                                                same, !shared.batch_norm));
  }
  if (!shared.batch_norm) return;
  // BatchNorm2d draws nothing from an Rng: these layers leave the convs' initial weights as they were.
  auto width = [&](int level) { return shared.base << level; };
  enc = register_module("enc", std::make_shared<ModuleList<BlockNorms>>());
  for (int level = 0; level < shared.depth; ++level) enc->add(std::make_shared<BlockNorms>(width(level)));
  bottleneck = register_module("bottleneck", std::make_shared<BlockNorms>(width(shared.depth)));
  if (!shared.decoder) return;
  dec = register_module("dec", std::make_shared<ModuleList<BlockNorms>>());
  for (int block = 0; block < shared.depth; ++block)
    dec->add(std::make_shared<BlockNorms>(width(shared.depth - 1 - block)));
}

nn::Tensor decode_block(ConvBlock& block, const nn::Tensor& upsampled, const nn::Tensor& skip,
                        const nn::ForwardScope& scope, std::string_view skip_from, BlockNorms* norms) {
  nn::Tensor merged = nn::concat({upsampled, skip}, 1);
  if (scope) scope.op("concat", "Concat", merged, "skip: " + std::string(skip_from));
  nn::Tensor h = block.forward(merged, scope, nullptr, norms);
  scope.output(h);
  return h;
}

UNetStream::Encoded UNetStream::encode(const nn::Tensor& x, nn::Rng& dropout_rng,
                                       const nn::ForwardScope& scope, StreamOwnLayers* own) {
  Encoded out;
  nn::Tensor h = x;
  const nn::ForwardScope enc = scope.child("enc");
  const nn::Conv2d* first_conv = own ? own->stem.get() : nullptr;
  for (std::size_t level = 0; level < enc_->size(); ++level) {
    const nn::ForwardScope block = enc.child(static_cast<int64_t>(level));
    h = (*enc_)[level].forward(h, block, level == 0 ? first_conv : nullptr,
                               own ? own->enc_norms(static_cast<int>(level)) : nullptr);
    block.output(h);
    out.skips.push_back(h);
    h = nn::max_pool2d(h, 2);
    block.op("pool", "MaxPool2d", h);
  }
  const nn::ForwardScope bottleneck = scope.child("bottleneck");
  h = bottleneck_->forward(h, bottleneck, nullptr, own ? own->bottleneck.get() : nullptr);
  if (options_.dropout > 0.0f) {
    h = nn::dropout(h, options_.dropout, is_training(), dropout_rng);
    bottleneck.op("dropout", "Dropout", h);
  }
  bottleneck.output(h);
  out.bottleneck = h;
  return out;
}

nn::Tensor UNetStream::upsample(int block, const nn::Tensor& below,
                                const nn::ForwardScope& scope) {
  if (!dec_) throw std::logic_error("UNetStream::upsample on an encoder-only stream");
  return (*dec_)[block].upsample(below, scope.child("dec").child(block));
}

nn::Tensor UNetStream::decode(int block, const nn::Tensor& upsampled, const nn::Tensor& skip,
                              const nn::ForwardScope& scope, std::string_view skip_from,
                              StreamOwnLayers* own) {
  if (!dec_) throw std::logic_error("UNetStream::decode on an encoder-only stream");
  return decode_block((*dec_)[block], upsampled, skip, scope.child("dec").child(block), skip_from,
                      own ? own->dec_norms(block) : nullptr);
}

}  // namespace roadfuse::fusion
