// Segmentation losses over the valid pixels of a batch. Sums are taken in double: a 4x1x128x416
// batch has 200k terms.
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "nn/autograd.h"
#include "nn/ops.h"

namespace roadfuse::nn {

namespace {

void check_loss_inputs(const char* op, const Tensor& logits, const Tensor& target,
                       const Tensor& valid) {
  if (!logits.defined() || !target.defined())
    throw std::invalid_argument(std::string(op) + ": logits and target must be defined");
  if (target.shape() != logits.shape())
    throw std::invalid_argument(std::string(op) + ": target " + shape_str(target.shape()) +
                                " must have the shape of logits " + shape_str(logits.shape()));
  if (valid.defined() && valid.shape() != logits.shape())
    throw std::invalid_argument(std::string(op) + ": valid mask " + shape_str(valid.shape()) +
                                " must have the shape of logits " + shape_str(logits.shape()));
}

bool is_valid(const Tensor& valid, int64_t i) {
  return !valid.defined() || valid.data()[i] != 0.0f;
}

double sigmoid_of(double z) {
  return z >= 0.0 ? 1.0 / (1.0 + std::exp(-z)) : std::exp(z) / (1.0 + std::exp(z));
}

}  // namespace

Tensor binary_cross_entropy_with_logits(const Tensor& logits, const Tensor& target,
                                        const Tensor& valid, float pos_weight) {
  check_loss_inputs("binary_cross_entropy_with_logits", logits, target, valid);
  const int64_t n = logits.numel();
  const float* z = logits.data();
  const float* t = target.data();
  // As PyTorch: (1 - t) z + (1 + (pw - 1) t) softplus(-z), with
  // softplus(-z) = log1p(exp(-|z|)) + max(-z, 0), which never overflows.
  double total = 0.0;
  int64_t valid_count = 0;
  for (int64_t i = 0; i < n; ++i) {
    if (!is_valid(valid, i)) continue;
    const double zi = z[i], ti = t[i];
    const double softplus_neg = std::log1p(std::exp(-std::abs(zi))) + std::max(-zi, 0.0);
    total += (1.0 - ti) * zi + (1.0 + (pos_weight - 1.0) * ti) * softplus_neg;
    ++valid_count;
  }
  // No valid pixel: nothing to learn from, so loss 0 and zero gradient rather than 0/0.
  const double denominator = valid_count > 0 ? static_cast<double>(valid_count) : 1.0;
  Tensor loss = Tensor::scalar(static_cast<float>(total / denominator));
  if (autograd::should_record({&logits})) {
    autograd::record(loss, [logits = logits, target = target, valid = valid, loss, pos_weight,
                            denominator, n]() mutable {
      const double scale = loss.grad()[0] / denominator;
      const float* zv = logits.data();
      const float* tv = target.data();
      float* dz = logits.grad();
      for (int64_t i = 0; i < n; ++i) {
        if (!is_valid(valid, i)) continue;
        const double ti = tv[i];
        // d/dz = (1 - t) - (1 + (pw - 1) t) (1 - sigmoid(z))
        const double d = (1.0 - ti) - (1.0 + (pos_weight - 1.0) * ti) * sigmoid_of(-zv[i]);
        dz[i] += static_cast<float>(scale * d);
      }
    });
  }
  return loss;
}

Tensor soft_dice_loss(const Tensor& logits, const Tensor& target, const Tensor& valid,
                      float smooth) {
  check_loss_inputs("soft_dice_loss", logits, target, valid);
  if (!(smooth >= 0.0f))
    throw std::invalid_argument("soft_dice_loss: smooth must be >= 0, got " +
                                std::to_string(smooth));
  const int64_t n = logits.numel();
  const float* z = logits.data();
  const float* t = target.data();
  double intersection = 0.0, total = 0.0;  // sum(p t), sum(p) + sum(t)
  for (int64_t i = 0; i < n; ++i) {
    if (!is_valid(valid, i)) continue;
    const double p = sigmoid_of(z[i]);
    intersection += p * t[i];
    total += p + t[i];
  }
  const double numerator = 2.0 * intersection + smooth;
  const double denominator = total + smooth;
  // With smooth 0 and nothing to compare (no valid pixel, or p = t = 0 everywhere): loss 0.
  const bool degenerate = denominator <= 0.0;
  Tensor loss =
      Tensor::scalar(degenerate ? 0.0f : static_cast<float>(1.0 - numerator / denominator));
  if (autograd::should_record({&logits})) {
    autograd::record(loss, [logits = logits, target = target, valid = valid, loss, numerator,
                            denominator, degenerate, n]() mutable {
      if (degenerate) return;
      const double upstream = loss.grad()[0];
      const float* zv = logits.data();
      const float* tv = target.data();
      float* dz = logits.grad();
      for (int64_t i = 0; i < n; ++i) {
        if (!is_valid(valid, i)) continue;
        const double p = sigmoid_of(zv[i]);
        // d loss / d p = -(2 t D - N) / D^2, then d p / d z = p (1 - p).
        const double d_p = -(2.0 * tv[i] * denominator - numerator) / (denominator * denominator);
        dz[i] += static_cast<float>(upstream * d_p * p * (1.0 - p));
      }
    });
  }
  return loss;
}

}  // namespace roadfuse::nn
