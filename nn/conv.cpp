// conv2d, conv2d_relu and conv_transpose2d: shape checks, output shape, and the tape entry. The arithmetic is in
// the kernels behind the dispatchers of nn/conv_kernels.h.
#include <stdexcept>
#include <string>

#include "nn/autograd.h"
#include "nn/conv_algorithm.h"
#include "nn/conv_kernels.h"
#include "nn/conv_winograd.h"
#include "nn/ops.h"
#include "nn/precision.h"

namespace roadfuse::nn {

namespace {

[[noreturn]] void fail(const char* op, const std::string& what) {
  throw std::invalid_argument(std::string(op) + ": " + what);
}

// Checks the shapes shared by both convolutions; weight_out_dim is the weight dim holding
// the output channels (0 for OIHW, 1 for IOHW).
void check_conv_shapes(const char* op, const Tensor& input, const Tensor& weight,
                       const Tensor& bias, int weight_out_dim, int stride, int padding,
                       int dilation) {
  if (!input.defined() || input.rank() != 4)
    fail(op, "input must be 4-D NCHW, got " +
                 (input.defined() ? shape_str(input.shape()) : std::string("undefined")));
  if (!weight.defined() || weight.rank() != 4)
    fail(op, "weight must be 4-D, got " +
                 (weight.defined() ? shape_str(weight.shape()) : std::string("undefined")));
  if (weight.size(2) != weight.size(3))
    fail(op, "weight " + shape_str(weight.shape()) + " must have a square kernel");
  const int64_t weight_in = weight.size(weight_out_dim == 0 ? 1 : 0);
  if (input.size(1) != weight_in)
    fail(op, "input " + shape_str(input.shape()) + " has " + std::to_string(input.size(1)) +
                 " channels but weight " + shape_str(weight.shape()) + " expects " +
                 std::to_string(weight_in));
  const int64_t out_channels = weight.size(weight_out_dim);
  if (bias.defined() && (bias.rank() != 1 || bias.size(0) != out_channels))
    fail(op, "bias must have shape [" + std::to_string(out_channels) + "], got " +
                 shape_str(bias.shape()));
  if (stride < 1) fail(op, "stride must be >= 1, got " + std::to_string(stride));
  if (padding < 0) fail(op, "padding must be >= 0, got " + std::to_string(padding));
  if (dilation < 1) fail(op, "dilation must be >= 1, got " + std::to_string(dilation));
}

float* grad_if_required(Tensor& t) {
  return (t.defined() && t.requires_grad()) ? t.grad() : nullptr;
}

ConvGeometry conv2d_geometry(const char* op, const Tensor& input, const Tensor& weight,
                             const Tensor& bias, const Conv2dOptions& options) {
  check_conv_shapes(op, input, weight, bias, 0, options.stride, options.padding, options.dilation);
  ConvGeometry g;
  g.N = static_cast<int>(input.size(0));
  g.C = static_cast<int>(input.size(1));
  g.H = static_cast<int>(input.size(2));
  g.W = static_cast<int>(input.size(3));
  g.O = static_cast<int>(weight.size(0));
  g.K = static_cast<int>(weight.size(2));
  g.stride = options.stride;
  g.padding = options.padding;
  g.dilation = options.dilation;
  g.OH = static_cast<int>(conv_output_size(g.H, g.K, options));
  g.OW = static_cast<int>(conv_output_size(g.W, g.K, options));
  const int span = g.dilation * (g.K - 1) + 1;
  if (g.H + 2 * g.padding < span || g.W + 2 * g.padding < span)
    fail(op, "input " + shape_str(input.shape()) + " with padding " + std::to_string(g.padding) +
                 " is smaller than the dilated kernel (" + std::to_string(span) + ")");
  return g;
}

// The kernels of one conv2d: bf16, Winograd or the fp32 dispatchers (direct / tiled), chosen
// when the forward runs and kept for its backward.
struct ConvKernels {
  using Forward = void (*)(const float*, const float*, const float*, float*, const ConvGeometry&);
  using Backward = void (*)(const float*, const float*, const float*, float*, float*, float*,
                            const ConvGeometry&);
  Forward forward;
  Forward relu_forward;
  Backward backward;
};

void winograd_forward(const float* x, const float* w, const float* b, float* y,
                      const ConvGeometry& g) {
  conv2d_forward_winograd(x, w, b, y, g);
}
void winograd_relu_forward(const float* x, const float* w, const float* b, float* y,
                           const ConvGeometry& g) {
  conv2d_relu_forward_winograd(x, w, b, y, g);
}
void winograd_backward(const float* x, const float* w, const float* dy, float* dx, float* dw,
                       float* db, const ConvGeometry& g) {
  conv2d_backward_winograd(x, w, dy, dx, dw, db, g);
}

ConvKernels conv2d_kernels(const ConvGeometry& g, bool bf16) {
  if (bf16) return {conv2d_forward_bf16, conv2d_relu_forward_bf16, conv2d_backward_bf16};
  if (conv2d_uses_winograd(g)) return {winograd_forward, winograd_relu_forward, winograd_backward};
  return {conv2d_forward, conv2d_relu_forward, conv2d_backward};
}

thread_local bool g_shapes_only = false;

// True when the convolution's arithmetic can be skipped (ShapesOnlyGuard, no gradients).
bool shapes_only() { return g_shapes_only && !autograd::grad_enabled(); }

}  // namespace

ShapesOnlyGuard::ShapesOnlyGuard() : previous_(g_shapes_only) { g_shapes_only = true; }
ShapesOnlyGuard::~ShapesOnlyGuard() { g_shapes_only = previous_; }

Tensor conv2d(const Tensor& input, const Tensor& weight, const Tensor& bias,
              const Conv2dOptions& options) {
  const ConvGeometry g = conv2d_geometry("conv2d", input, weight, bias, options);
  const bool bf16 = conv_precision() == Precision::bf16;  // the backward runs in the forward's
  if (!bf16 && active_conv_shape_recorder()) active_conv_shape_recorder()->add(g);
  if (shapes_only()) return Tensor::zeros({g.N, g.O, g.OH, g.OW});
  Tensor output = Tensor::empty({g.N, g.O, g.OH, g.OW});
  const ConvKernels kernels = conv2d_kernels(g, bf16);  // ... and algorithm
  kernels.forward(input.data(), weight.data(), bias.defined() ? bias.data() : nullptr,
                  output.data(), g);
  if (autograd::should_record({&input, &weight, &bias})) {
    autograd::record(output, [input = input, weight = weight, bias = bias, output, g,
                              kernels]() mutable {
      kernels.backward(input.data(), weight.data(), output.grad(), grad_if_required(input),
                       grad_if_required(weight), grad_if_required(bias), g);
    });
  }
  return output;
}

Tensor conv2d_relu(const Tensor& input, const Tensor& weight, const Tensor& bias,
                   const Conv2dOptions& options) {
  const ConvGeometry g = conv2d_geometry("conv2d_relu", input, weight, bias, options);
  const bool bf16 = conv_precision() == Precision::bf16;
  if (!bf16 && active_conv_shape_recorder()) active_conv_shape_recorder()->add(g);
  if (shapes_only()) return Tensor::zeros({g.N, g.O, g.OH, g.OW});
  Tensor output = Tensor::empty({g.N, g.O, g.OH, g.OW});
  const ConvKernels kernels = conv2d_kernels(g, bf16);
  kernels.relu_forward(input.data(), weight.data(), bias.defined() ? bias.data() : nullptr,
                       output.data(), g);
  if (autograd::should_record({&input, &weight, &bias})) {
    autograd::record(output, [input = input, weight = weight, bias = bias, output, g,
                              kernels]() mutable {
      // relu'(pre) = [pre > 0] = [output > 0]. The output's gradient is read by this closure
      // only, so it is masked in place instead of into a second map-sized buffer.
      // The bias gradient is summed in the same pass.
      float* grad = output.grad();
      mask_by_positive(grad, output.data(), grad_if_required(bias), g.N, g.O,
                       int64_t{g.OH} * g.OW);
      kernels.backward(input.data(), weight.data(), grad, grad_if_required(input),
                       grad_if_required(weight), nullptr, g);
    });
  }
  return output;
}

Tensor conv_transpose2d(const Tensor& input, const Tensor& weight, const Tensor& bias,
                        const ConvTranspose2dOptions& options) {
  const char* op = "conv_transpose2d";
  check_conv_shapes(op, input, weight, bias, 1, options.stride, options.padding, options.dilation);
  // PyTorch's rule: the extra rows must not reach a full stride (or dilation) step.
  if (options.output_padding < 0 ||
      (options.output_padding >= options.stride && options.output_padding >= options.dilation))
    fail(op, "output_padding must be >= 0 and smaller than stride or dilation, got " +
                 std::to_string(options.output_padding) + " with stride " +
                 std::to_string(options.stride) + " and dilation " +
                 std::to_string(options.dilation));
  ConvGeometry g;
  g.N = static_cast<int>(input.size(0));
  g.C = static_cast<int>(input.size(1));
  g.H = static_cast<int>(input.size(2));
  g.W = static_cast<int>(input.size(3));
  g.O = static_cast<int>(weight.size(1));
  g.K = static_cast<int>(weight.size(2));
  g.stride = options.stride;
  g.padding = options.padding;
  g.dilation = options.dilation;
  g.output_padding = options.output_padding;
  g.OH = static_cast<int>(conv_transpose_output_size(g.H, g.K, options));
  g.OW = static_cast<int>(conv_transpose_output_size(g.W, g.K, options));
  if (g.OH <= 0 || g.OW <= 0)
    fail(op, "input " + shape_str(input.shape()) + " with padding " + std::to_string(g.padding) +
                 " gives an empty output (" + std::to_string(g.OH) + "x" + std::to_string(g.OW) +
                 ")");

  if (shapes_only()) return Tensor::zeros({g.N, g.O, g.OH, g.OW});
  Tensor output = Tensor::empty({g.N, g.O, g.OH, g.OW});
  conv_transpose2d_forward(input.data(), weight.data(), bias.defined() ? bias.data() : nullptr,
                           output.data(), g);
  if (autograd::should_record({&input, &weight, &bias})) {
    autograd::record(output, [input = input, weight = weight, bias = bias, output, g]() mutable {
      conv_transpose2d_backward(input.data(), weight.data(), output.grad(), grad_if_required(input),
                                grad_if_required(weight), grad_if_required(bias), g);
    });
  }
  return output;
}

}  // namespace roadfuse::nn
