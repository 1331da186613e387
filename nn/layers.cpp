// The layer modules of nn/layers.h, initialised as their torch.nn namesakes.
#include "nn/layers.h"

#include <cmath>
#include <stdexcept>
#include <string>

namespace roadfuse::nn {

namespace {

void check_layer_sizes(const char* layer, int in_channels, int out_channels, int kernel) {
  if (in_channels < 1 || out_channels < 1 || kernel < 1)
    throw std::invalid_argument(std::string(layer) +
                                ": in_channels, out_channels and kernel must "
                                "be >= 1, got " +
                                std::to_string(in_channels) + ", " + std::to_string(out_channels) +
                                ", " + std::to_string(kernel));
}

// torch's reset_parameters(): kaiming_uniform(a = sqrt(5)) for the weight, then the bias from
// U(-1/sqrt(fan_in), 1/sqrt(fan_in)), in that order of draws.
void reset_conv_parameters(Tensor& weight, Tensor& bias, Rng& rng) {
  kaiming_uniform_(weight, rng, std::sqrt(5.0));
  if (bias.defined()) {
    const float bound = static_cast<float>(1.0 / std::sqrt(static_cast<double>(fan_in(weight))));
    uniform_(bias, rng, -bound, bound);
  }
}

}  // namespace

Conv2d::Conv2d(int in_channels_, int out_channels_, int kernel_, Rng& rng, Conv2dOptions options_,
               bool with_bias)
    : in_channels(in_channels_), out_channels(out_channels_), kernel(kernel_), options(options_) {
  check_layer_sizes("Conv2d", in_channels, out_channels, kernel);
  weight = register_parameter("weight", Tensor::empty({out_channels, in_channels, kernel, kernel}));
  if (with_bias) bias = register_parameter("bias", Tensor::empty({out_channels}));
  reset_conv_parameters(weight, bias, rng);
}

Tensor Conv2d::forward(const Tensor& x) const { return conv2d(x, weight, bias, options); }

Tensor Conv2d::forward_relu(const Tensor& x) const { return conv2d_relu(x, weight, bias, options); }

ConvTranspose2d::ConvTranspose2d(int in_channels_, int out_channels_, int kernel_, Rng& rng,
                                 ConvTranspose2dOptions options_, bool with_bias)
    : in_channels(in_channels_), out_channels(out_channels_), kernel(kernel_), options(options_) {
  check_layer_sizes("ConvTranspose2d", in_channels, out_channels, kernel);
  // IOHW, so fan_in (dim 1 times the kernel area) counts output channels, exactly as torch does.
  weight = register_parameter("weight", Tensor::empty({in_channels, out_channels, kernel, kernel}));
  if (with_bias) bias = register_parameter("bias", Tensor::empty({out_channels}));
  reset_conv_parameters(weight, bias, rng);
}

Tensor ConvTranspose2d::forward(const Tensor& x) const {
  return conv_transpose2d(x, weight, bias, options);
}

BatchNorm2d::BatchNorm2d(int channels_, float eps_, float momentum_)
    : channels(channels_), eps(eps_), momentum(momentum_) {
  if (channels < 1)
    throw std::invalid_argument("BatchNorm2d: channels must be >= 1, got " +
                                std::to_string(channels));
  weight = register_parameter("weight", Tensor::ones({channels}));
  bias = register_parameter("bias", Tensor::zeros({channels}));
  running_mean = register_buffer("running_mean", Tensor::zeros({channels}));
  running_var = register_buffer("running_var", Tensor::ones({channels}));
  // A 0-dim tensor as in torch's state_dict (float here; torch stores int64).
  num_batches_tracked = register_buffer("num_batches_tracked", Tensor::zeros({}));
}

Tensor BatchNorm2d::forward(const Tensor& x) {
  const bool training = is_training();
  Tensor y = batch_norm2d(x, weight, bias, running_mean, running_var, training, momentum, eps);
  if (training) num_batches_tracked.data()[0] += 1.0f;
  return y;
}

}  // namespace roadfuse::nn
