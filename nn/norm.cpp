// batch_norm2d and dropout.
#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "nn/autograd.h"
#include "nn/ops.h"
#include "nn/rng.h"

namespace roadfuse::nn {

namespace {

void require_channel_vector(const char* field, const Tensor& t, int64_t channels,
                            bool may_be_undefined) {
  if (!t.defined()) {
    if (may_be_undefined) return;
    throw std::invalid_argument(std::string("batch_norm2d: ") + field + " is undefined");
  }
  if (t.rank() != 1 || t.size(0) != channels)
    throw std::invalid_argument(std::string("batch_norm2d: ") + field + " must have shape [" +
                                std::to_string(channels) + "], got " + shape_str(t.shape()));
}

}  // namespace

Tensor batch_norm2d(const Tensor& x, const Tensor& weight, const Tensor& bias, Tensor& running_mean,
                    Tensor& running_var, bool training, float momentum, float eps) {
  if (!x.defined() || x.rank() != 4)
    throw std::invalid_argument("batch_norm2d: input must be 4-D NCHW, got " +
                                (x.defined() ? shape_str(x.shape()) : "undefined"));
  const int64_t N = x.size(0), C = x.size(1), plane = x.size(2) * x.size(3);
  const int64_t count = N * plane;  // values per channel
  require_channel_vector("weight", weight, C, true);
  require_channel_vector("bias", bias, C, true);
  require_channel_vector("running_mean", running_mean, C, false);
  require_channel_vector("running_var", running_var, C, false);
  if (training && count < 2)
    throw std::invalid_argument(
        "batch_norm2d: training needs more than one value per channel, "
        "got input " +
        shape_str(x.shape()));

  // Per channel: the mean subtracted and 1/sqrt(var + eps), kept for backward.
  auto mean = std::make_shared<std::vector<float>>(static_cast<std::size_t>(C));
  auto invstd = std::make_shared<std::vector<float>>(static_cast<std::size_t>(C));
  const float* in = x.data();
  for (int64_t c = 0; c < C; ++c) {
    const std::size_t ci = static_cast<std::size_t>(c);
    if (training) {
      double total = 0.0;
      for (int64_t n = 0; n < N; ++n)
        for (int64_t p = 0; p < plane; ++p) total += in[(n * C + c) * plane + p];
      const double mu = total / static_cast<double>(count);
      double squares = 0.0;
      for (int64_t n = 0; n < N; ++n)
        for (int64_t p = 0; p < plane; ++p) {
          const double d = in[(n * C + c) * plane + p] - mu;
          squares += d * d;
        }
      const double biased_var = squares / static_cast<double>(count);
      (*mean)[ci] = static_cast<float>(mu);
      (*invstd)[ci] = static_cast<float>(1.0 / std::sqrt(biased_var + eps));
      // PyTorch normalises with the biased variance but tracks the unbiased one.
      const double unbiased_var = squares / static_cast<double>(count - 1);
      float& rm = running_mean.data()[c];
      float& rv = running_var.data()[c];
      rm = static_cast<float>((1.0 - momentum) * rm + momentum * mu);
      rv = static_cast<float>((1.0 - momentum) * rv + momentum * unbiased_var);
    } else {
      (*mean)[ci] = running_mean.data()[c];
      (*invstd)[ci] =
          static_cast<float>(1.0 / std::sqrt(static_cast<double>(running_var.data()[c]) + eps));
    }
  }

  Tensor output = Tensor::empty(x.shape());
  float* out = output.data();
  for (int64_t n = 0; n < N; ++n)
    for (int64_t c = 0; c < C; ++c) {
      const std::size_t ci = static_cast<std::size_t>(c);
      const float w = weight.defined() ? weight.data()[c] : 1.0f;
      const float b = bias.defined() ? bias.data()[c] : 0.0f;
      const float mu = (*mean)[ci], is = (*invstd)[ci];
      const float* src = in + (n * C + c) * plane;
      float* dst = out + (n * C + c) * plane;
      for (int64_t p = 0; p < plane; ++p) dst[p] = (src[p] - mu) * is * w + b;
    }

  if (autograd::should_record({&x, &weight, &bias})) {
    autograd::record(output, [x = x, weight = weight, bias = bias, output, mean, invstd, training,
                              N, C, plane, count]() mutable {
      const float* dy = output.grad();
      const float* xv = x.data();
      float* dx = x.requires_grad() ? x.grad() : nullptr;
      float* dw = (weight.defined() && weight.requires_grad()) ? weight.grad() : nullptr;
      float* db = (bias.defined() && bias.requires_grad()) ? bias.grad() : nullptr;
      for (int64_t c = 0; c < C; ++c) {
        const std::size_t ci = static_cast<std::size_t>(c);
        const double mu = (*mean)[ci], is = (*invstd)[ci];
        double sum_dy = 0.0, sum_dy_xhat = 0.0;
        for (int64_t n = 0; n < N; ++n)
          for (int64_t p = 0; p < plane; ++p) {
            const int64_t i = (n * C + c) * plane + p;
            sum_dy += dy[i];
            sum_dy_xhat += dy[i] * (xv[i] - mu) * is;
          }
        if (db) db[c] += static_cast<float>(sum_dy);
        if (dw) dw[c] += static_cast<float>(sum_dy_xhat);
        if (!dx) continue;
        const double w = weight.defined() ? weight.data()[c] : 1.0;
        // Training: the batch statistics depend on x too, which removes the mean of dy and its
        // component along xhat. Eval: the statistics are constants.
        const double mean_dy = training ? sum_dy / static_cast<double>(count) : 0.0;
        const double mean_dy_xhat = training ? sum_dy_xhat / static_cast<double>(count) : 0.0;
        for (int64_t n = 0; n < N; ++n)
          for (int64_t p = 0; p < plane; ++p) {
            const int64_t i = (n * C + c) * plane + p;
            const double xhat = (xv[i] - mu) * is;
            dx[i] += static_cast<float>(w * is * (dy[i] - mean_dy - xhat * mean_dy_xhat));
          }
      }
    });
  }
  return output;
}

Tensor dropout(const Tensor& x, float p, bool training, Rng& rng) {
  if (!(p >= 0.0f && p <= 1.0f))
    throw std::invalid_argument("dropout: p must be in [0, 1], got " + std::to_string(p));
  if (!training || p == 0.0f) return x;
  // mask[i] is 0 for a dropped value and 1/(1-p) for a kept one (all zero when p == 1).
  const int64_t n = x.numel();
  auto mask = std::make_shared<std::vector<float>>(static_cast<std::size_t>(n));
  const float keep_scale = p < 1.0f ? 1.0f / (1.0f - p) : 0.0f;
  for (int64_t i = 0; i < n; ++i)
    (*mask)[static_cast<std::size_t>(i)] = rng.uniform() < 1.0f - p ? keep_scale : 0.0f;
  Tensor output = Tensor::empty(x.shape());
  const float* in = x.data();
  float* out = output.data();
  for (int64_t i = 0; i < n; ++i) out[i] = in[i] * (*mask)[static_cast<std::size_t>(i)];
  if (autograd::should_record({&x})) {
    autograd::record(output, [x = x, output, mask, n]() mutable {
      const float* dy = output.grad();
      float* dx = x.grad();
      for (int64_t i = 0; i < n; ++i) dx[i] += dy[i] * (*mask)[static_cast<std::size_t>(i)];
    });
  }
  return output;
}

}  // namespace roadfuse::nn
