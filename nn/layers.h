#pragma once
// Layer modules with PyTorch's names, parameter names and default initialisation.
#include "nn/module.h"
#include "nn/ops.h"
#include "nn/rng.h"

namespace roadfuse::nn {

// weight [out, in, k, k] (OIHW), bias [out]. Init: kaiming_uniform(a = sqrt(5)) for the weight,
// U(-1/sqrt(fan_in), 1/sqrt(fan_in)) for the bias, as torch.nn.Conv2d.
class Conv2d : public Module {
 public:
  Conv2d(int in_channels, int out_channels, int kernel, Rng& rng, Conv2dOptions options = {},
         bool bias = true);
  Tensor forward(const Tensor& x) const;
  // relu(forward(x)) as one op (conv2d_relu): keeps no pre-activation map.
  Tensor forward_relu(const Tensor& x) const;
  Tensor weight, bias;
  int in_channels, out_channels, kernel;
  Conv2dOptions options;
};

// weight [in, out, k, k] (IOHW), bias [out]; fan_in = out * k * k, as torch.nn.ConvTranspose2d.
class ConvTranspose2d : public Module {
 public:
  ConvTranspose2d(int in_channels, int out_channels, int kernel, Rng& rng,
                  ConvTranspose2dOptions options = {}, bool bias = true);
  Tensor forward(const Tensor& x) const;
  Tensor weight, bias;
  int in_channels, out_channels, kernel;
  ConvTranspose2dOptions options;
};

class MaxPool2d : public Module {
 public:
  explicit MaxPool2d(int kernel, int stride = 0) : kernel(kernel), stride(stride) {}
  Tensor forward(const Tensor& x) const { return max_pool2d(x, kernel, stride); }
  int kernel, stride;
};

// weight = 1, bias = 0; buffers running_mean = 0, running_var = 1, num_batches_tracked.
class BatchNorm2d : public Module {
 public:
  explicit BatchNorm2d(int channels, float eps = 1e-5f, float momentum = 0.1f);
  Tensor forward(const Tensor& x);
  Tensor weight, bias, running_mean, running_var, num_batches_tracked;
  int channels;
  float eps, momentum;
};

// --- initialisation (nn/init.cpp), from our Rng ---
// fan_in of a weight: shape[1] * prod(shape[2:]) (PyTorch's _calculate_fan_in_and_fan_out).
int64_t fan_in(const Tensor& weight);
// U(-b, b), b = gain * sqrt(3 / fan_in), gain = sqrt(2 / (1 + a^2)).
void kaiming_uniform_(Tensor& weight, Rng& rng, double a = 0.0);
// N(0, gain / sqrt(fan_in)), gain = sqrt(2 / (1 + a^2)).
void kaiming_normal_(Tensor& weight, Rng& rng, double a = 0.0);
void uniform_(Tensor& t, Rng& rng, float from, float to);

}  // namespace roadfuse::nn
