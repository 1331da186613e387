#include "fusion/unet.h"

#include <stdexcept>
#include <string>

#include "nn/ops.h"

namespace roadfuse::fusion {

ConvBlock::ConvBlock(int in, int out, bool batch_norm, nn::Rng& rng, int upsample_from)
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
  conv1 = register_module("conv1", std::make_shared<nn::Conv2d>(in, out, 3, rng, same, !batch_norm));
  if (batch_norm) bn1 = register_module("bn1", std::make_shared<nn::BatchNorm2d>(out));
  conv2 = register_module("conv2", std::make_shared<nn::Conv2d>(out, out, 3, rng, same, !batch_norm));
  if (batch_norm) bn2 = register_module("bn2", std::make_shared<nn::BatchNorm2d>(out));
}

nn::Tensor ConvBlock::forward(const nn::Tensor& x) {
  // Without batch norm each conv + ReLU is one fused op, which keeps no pre-activation map.
  nn::Tensor h = bn1 ? nn::relu(bn1->forward(conv1->forward(x))) : conv1->forward_relu(x);
  return bn2 ? nn::relu(bn2->forward(conv2->forward(h))) : conv2->forward_relu(h);
}

nn::Tensor ConvBlock::upsample(const nn::Tensor& x) const {
  if (!up) throw std::logic_error("ConvBlock::upsample on a block without an up layer");
  return up->forward(x);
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
    enc_->add(std::make_shared<ConvBlock>(in, width(level), options.batch_norm, rng));
    in = width(level);
  }
  bottleneck_ = register_module(
      "bottleneck", std::make_shared<ConvBlock>(in, width(depth), options.batch_norm, rng));
  dec_ = register_module("dec", std::make_shared<ModuleList<ConvBlock>>());
  int below = width(depth);
  for (int block = 0; block < depth; ++block) {
    int level = depth - 1 - block;
    int skip = options.skip_channels.empty() ? width(level) : options.skip_channels[block];
    dec_->add(std::make_shared<ConvBlock>(width(level) + skip, width(level), options.batch_norm,
                                          rng, below));
    below = width(level);
  }
}

UNetStream::Encoded UNetStream::encode(const nn::Tensor& x, nn::Rng& dropout_rng) {
  Encoded out;
  nn::Tensor h = x;
  for (std::size_t level = 0; level < enc_->size(); ++level) {
    h = (*enc_)[level].forward(h);
    out.skips.push_back(h);
    h = nn::max_pool2d(h, 2);
  }
  h = bottleneck_->forward(h);
  if (options_.dropout > 0.0f) h = nn::dropout(h, options_.dropout, is_training(), dropout_rng);
  out.bottleneck = h;
  return out;
}

nn::Tensor UNetStream::decode(int block, const nn::Tensor& below, const nn::Tensor& skip) {
  ConvBlock& b = (*dec_)[block];
  nn::Tensor upsampled = b.upsample(below);
  return b.forward(nn::concat({upsampled, skip}, 1));
}

}  // namespace roadfuse::fusion
