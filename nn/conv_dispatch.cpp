// Dispatchers behind conv2d / conv_transpose2d: the fastest kernel that supports a geometry.
// The row-tiled implicit GEMM (nn/conv_fast.cpp) handles every conv2d geometry; transposed
// convs other than the non-overlapping stride == K case fall back to the reference kernels.
// Winograd F(2x2,3x3) (nn/conv_winograd.h) is tested but not dispatched: with its scalar
// transforms it measured no faster than the tiled GEMM on the U-Net's shapes (2-core Zen 5),
// so it waits for vectorised transforms.
#include "nn/conv_fast.h"
#include "nn/conv_kernels.h"
#include "nn/threads.h"

namespace roadfuse::nn {

void conv2d_forward(const float* x, const float* w, const float* b, float* y,
                    const ConvGeometry& g) {
  conv2d_forward_tiled(x, w, b, y, g);
}

void conv2d_relu_forward(const float* x, const float* w, const float* b, float* y,
                         const ConvGeometry& g) {
  conv2d_relu_forward_tiled(x, w, b, y, g);
}

void mask_by_positive(float* grad, const float* y, int64_t n) {
  const int threads = n > (int64_t{1} << 18) ? num_threads() : 1;
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int64_t i = 0; i < n; ++i)
    grad[i] = y[i] > 0.0f ? grad[i] : 0.0f;
}

void conv2d_backward(const float* x, const float* w, const float* dy, float* dx, float* dw,
                     float* db, const ConvGeometry& g) {
  conv2d_backward_tiled(x, w, dy, dx, dw, db, g);
}

void conv_transpose2d_forward(const float* x, const float* w, const float* b, float* y,
                              const ConvGeometry& g) {
  if (conv_transpose2d_gemm_supported(g))
    conv_transpose2d_forward_gemm(x, w, b, y, g);
  else
    conv_transpose2d_forward_reference(x, w, b, y, g);
}

void conv_transpose2d_backward(const float* x, const float* w, const float* dy, float* dx,
                               float* dw, float* db, const ConvGeometry& g) {
  if (conv_transpose2d_gemm_supported(g))
    conv_transpose2d_backward_gemm(x, w, dy, dx, dw, db, g);
  else
    conv_transpose2d_backward_reference(x, w, dy, dx, dw, db, g);
}

}  // namespace roadfuse::nn
