#pragma once
// Differentiable ops with PyTorch semantics. Images are NCHW, conv weights OIHW,
// transposed-conv weights IOHW (as torch.nn.ConvTranspose2d).
//
// Every op: forward assigns its output; when recording (autograd.h) its backward *adds* into
// the gradients of the inputs that require grad. An undefined `bias` means no bias.
#include <cstdint>
#include <vector>

#include "nn/tensor.h"

namespace roadfuse::nn {

class Rng;

struct Conv2dOptions {
  int stride = 1;
  int padding = 0;
  int dilation = 1;
};

struct ConvTranspose2dOptions {
  int stride = 1;
  int padding = 0;
  int output_padding = 0;
  int dilation = 1;
};

// The output size along one spatial axis, PyTorch's formulas (the one place they are written):
//   conv2d:           (size + 2*padding - dilation*(kernel-1) - 1) / stride + 1
//   conv_transpose2d: (size - 1)*stride - 2*padding + dilation*(kernel-1) + output_padding + 1
// They do not check that the input is large enough for the kernel (conv2d does).
constexpr int64_t conv_output_size(int64_t size, int64_t kernel, const Conv2dOptions& o = {}) {
  return (size + 2 * o.padding - o.dilation * (kernel - 1) - 1) / o.stride + 1;
}
constexpr int64_t conv_transpose_output_size(int64_t size, int64_t kernel,
                                             const ConvTranspose2dOptions& o = {}) {
  return (size - 1) * o.stride - 2 * o.padding + o.dilation * (kernel - 1) + o.output_padding + 1;
}

// --- convolution and pooling (nn/conv.cpp, nn/pool.cpp) ---
Tensor conv2d(const Tensor& input, const Tensor& weight, const Tensor& bias,
              const Conv2dOptions& options = {});
// relu(conv2d(input, weight, bias)) as one op that keeps only its output (the pre-activation map
// is never stored): the ReLU is applied inside the conv kernel, and backward masks the output
// gradient by output > 0 and runs the conv backward. Same values and gradients as the two ops.
// The output's own .grad is consumed (left masked) by its backward.
Tensor conv2d_relu(const Tensor& input, const Tensor& weight, const Tensor& bias,
                   const Conv2dOptions& options = {});
Tensor conv_transpose2d(const Tensor& input, const Tensor& weight, const Tensor& bias,
                        const ConvTranspose2dOptions& options = {});
// For forward passes that need only shapes (fusion::summarize): while one is alive on this
// thread and gradients are off, conv2d, conv2d_relu and conv_transpose2d check their arguments
// as always but skip the arithmetic and return zeros of the output's shape. The convolutions are
// nearly all of a U-Net's work, so a thesis-size summary costs milliseconds instead of a forward.
class ShapesOnlyGuard {
 public:
  ShapesOnlyGuard();
  ~ShapesOnlyGuard();
  ShapesOnlyGuard(const ShapesOnlyGuard&) = delete;
  ShapesOnlyGuard& operator=(const ShapesOnlyGuard&) = delete;

 private:
  bool previous_;
};
// stride 0 means stride = kernel. Floor mode, no padding. Remembers the argmax for backward.
Tensor max_pool2d(const Tensor& input, int kernel, int stride = 0);
// [N, C, H, W] -> [N, C, 1, 1], the mean of each plane (torch.nn.AdaptiveAvgPool2d(1)); summed in
// double, in one fixed order.
Tensor global_avg_pool2d(const Tensor& input);

// --- elementwise (nn/elementwise.cpp) ---
Tensor relu(const Tensor& x);
Tensor leaky_relu(const Tensor& x, float negative_slope = 0.01f);
Tensor sigmoid(const Tensor& x);
Tensor tanh(const Tensor& x);
Tensor add(const Tensor& a, const Tensor& b);  // same shape
Tensor mul(const Tensor& a, const Tensor& b);  // same shape
// x * s for a 4-D x and a 4-D s whose every dim is x's or 1, broadcast as PyTorch's `x * s`:
// [N, C, 1, 1] scales channels (squeeze-and-excitation), [N, 1, H, W] weights pixels (a spatial
// gate). The gradient of s sums over its broadcast dims in a fixed order (thread-count free).
Tensor mul_broadcast(const Tensor& x, const Tensor& s);
// Softmax over dim 1 of a 4-D tensor (torch.softmax(x, dim=1)): at every (n, h, w) the C values
// become exp(x - max) / sum. Across the streams of a fusion gate, one logit map per stream.
Tensor softmax_channels(const Tensor& x);
Tensor scale(const Tensor& x, float factor);
Tensor sum(const Tensor& x);   // scalar
Tensor mean(const Tensor& x);  // scalar

// --- shape (nn/shape_ops.cpp) ---
// Concatenates along `dim` (1 = channels for NCHW); all other dims must match.
Tensor concat(const std::vector<Tensor>& inputs, int dim = 1);
// Channels [begin, end) of an NCHW tensor.
Tensor slice_channels(const Tensor& x, int64_t begin, int64_t end);
enum class PadMode { Zeros, Replicate, Reflect };
// Pads H and W of an NCHW tensor.
Tensor pad2d(const Tensor& x, int top, int bottom, int left, int right,
             PadMode mode = PadMode::Zeros, float value = 0.0f);
// The window [top, top+height) x [left, left+width) of an NCHW tensor.
Tensor crop2d(const Tensor& x, int top, int left, int height, int width);

// --- normalisation and regularisation (nn/norm.cpp) ---
// Training: normalises with batch statistics and updates the running stats in place
// (momentum 0.1, unbiased running variance, as PyTorch). Eval: uses the running stats.
Tensor batch_norm2d(const Tensor& x, const Tensor& weight, const Tensor& bias,
                    Tensor& running_mean, Tensor& running_var, bool training,
                    float momentum = 0.1f, float eps = 1e-5f);
// Inverted dropout: zeroes with probability p and scales survivors by 1/(1-p) when training.
Tensor dropout(const Tensor& x, float p, bool training, Rng& rng);

// --- losses (nn/loss.cpp); return scalars ---
// Mean over the pixels where `valid` is nonzero (all pixels if `valid` is undefined) of
//   -[pos_weight * t * log(sigmoid(z)) + (1 - t) * log(1 - sigmoid(z))], computed stably.
// Gradients flow to `logits` only.
Tensor binary_cross_entropy_with_logits(const Tensor& logits, const Tensor& target,
                                        const Tensor& valid = Tensor(), float pos_weight = 1.0f);
// 1 - (2 * sum(p * t) + smooth) / (sum(p) + sum(t) + smooth), p = sigmoid(logits), over valid pixels.
Tensor soft_dice_loss(const Tensor& logits, const Tensor& target, const Tensor& valid = Tensor(),
                      float smooth = 1.0f);

}  // namespace roadfuse::nn
