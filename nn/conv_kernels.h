#pragma once
// Raw-buffer kernels behind conv2d and conv_transpose2d (nn/ops.h).
//
// The *_reference kernels (nn/conv_reference.cpp: im2col + Eigen GEMM) are the simple, obviously
// right versions: the test oracle, and what the dispatchers run for the transposed convs that
// are no plain GEMM (stride != K, padding, ...). Fast kernels have the same signatures; the
// dispatchers conv2d_forward / conv2d_backward / ... (nn/conv_dispatch.cpp) pick one for a
// geometry.
// Forward assigns `y`. Backward *adds* into dx, dw, db; any of them may be nullptr (not needed).
#include <cstdint>

namespace roadfuse::nn {

struct ConvGeometry {
  int N = 0;          // batch
  int C = 0;          // input channels
  int H = 0, W = 0;   // input size
  int O = 0;          // output channels
  int K = 0;          // kernel size (square)
  int stride = 1, padding = 0, dilation = 1;
  int output_padding = 0;  // transposed conv only
  int OH = 0, OW = 0; // output size
};

// conv2d: x [N,C,H,W], w [O,C,K,K] (OIHW), b [O] or nullptr, y [N,O,OH,OW].
void conv2d_forward_reference(const float* x, const float* w, const float* b, float* y,
                              const ConvGeometry& g);
void conv2d_backward_reference(const float* x, const float* w, const float* dy, float* dx,
                               float* dw, float* db, const ConvGeometry& g);

// conv_transpose2d: x [N,C,H,W], w [C,O,K,K] (IOHW), b [O] or nullptr, y [N,O,OH,OW],
// OH = conv_transpose_output_size(H, K, options) (nn/ops.h).
void conv_transpose2d_forward_reference(const float* x, const float* w, const float* b, float* y,
                                        const ConvGeometry& g);
void conv_transpose2d_backward_reference(const float* x, const float* w, const float* dy,
                                         float* dx, float* dw, float* db, const ConvGeometry& g);

// Dispatchers used by the ops: the fastest kernel that supports the geometry.
void conv2d_forward(const float* x, const float* w, const float* b, float* y,
                    const ConvGeometry& g);
void conv2d_backward(const float* x, const float* w, const float* dy, float* dx, float* dw,
                     float* db, const ConvGeometry& g);
// y = max(0, conv2d(x, w) + b), the ReLU applied while the output tile is hot.
void conv2d_relu_forward(const float* x, const float* w, const float* b, float* y,
                         const ConvGeometry& g);
// The same in bf16 mixed precision (nn/precision.h): stride-1 geometries on the bf16 kernels
// (nn/conv_direct.h), the others as the fp32 dispatchers above. Only when bf16_supported().
void conv2d_forward_bf16(const float* x, const float* w, const float* b, float* y,
                         const ConvGeometry& g);
void conv2d_backward_bf16(const float* x, const float* w, const float* dy, float* dx, float* dw,
                          float* db, const ConvGeometry& g);
void conv2d_relu_forward_bf16(const float* x, const float* w, const float* b, float* y,
                              const ConvGeometry& g);
// The ReLU's backward from its output, on [N, channels, pixels] maps: grad[i] = 0 where
// y[i] <= 0; with db, also db[c] += the sum of the masked grad over batch and pixels of channel c
// (the conv's bias gradient, taken in the same pass over the map).
void mask_by_positive(float* grad, const float* y, float* db, int N, int channels,
                      int64_t pixels);
void conv_transpose2d_forward(const float* x, const float* w, const float* b, float* y,
                              const ConvGeometry& g);
void conv_transpose2d_backward(const float* x, const float* w, const float* dy, float* dx,
                               float* dw, float* db, const ConvGeometry& g);

}  // namespace roadfuse::nn
