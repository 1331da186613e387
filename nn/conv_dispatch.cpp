// Dispatchers behind conv2d / conv_transpose2d: the fastest kernel that supports a geometry.
// Stride-1 conv2d runs on the direct AVX-512 kernels (nn/conv_direct.h) when the build has
// AVX-512 (the *_bf16 dispatchers: on the bf16 kernels, nn/precision.h); every other conv2d
// geometry on the row-tiled implicit GEMM (nn/conv_fast.cpp).
// Transposed convs other than the non-overlapping stride == K case fall back to the reference
// kernels.
#include <Eigen/Core>
#include <algorithm>

#include "nn/conv_direct.h"
#include "nn/conv_fast.h"
#include "nn/conv_kernels.h"
#include "nn/threads.h"

namespace roadfuse::nn {

void conv2d_forward(const float* x, const float* w, const float* b, float* y,
                    const ConvGeometry& g) {
  if (conv2d_direct_supported(g))
    conv2d_forward_direct(x, w, b, y, g);
  else
    conv2d_forward_tiled(x, w, b, y, g);
}

void conv2d_relu_forward(const float* x, const float* w, const float* b, float* y,
                         const ConvGeometry& g) {
  if (conv2d_direct_supported(g))
    conv2d_relu_forward_direct(x, w, b, y, g);
  else
    conv2d_relu_forward_tiled(x, w, b, y, g);
}

void mask_by_positive(float* grad, const float* y, float* db, int N, int channels,
                      int64_t pixels) {
  const int64_t work = int64_t{N} * channels * pixels;
  const int threads = std::max(1, std::min(threads_for(work, kParallelCopy), channels));
  // By channel, so each bias entry is summed by one thread in a fixed order.
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int c = 0; c < channels; ++c) {
    double total = 0.0;
    for (int n = 0; n < N; ++n) {
      float* g = grad + (int64_t{n} * channels + c) * pixels;
      const float* v = y + (int64_t{n} * channels + c) * pixels;
      for (int64_t i = 0; i < pixels; ++i) g[i] = v[i] > 0.0f ? g[i] : 0.0f;
      if (db) total += Eigen::Map<const Eigen::VectorXf>(g, pixels).sum();  // still in cache
    }
    if (db) db[c] += static_cast<float>(total);
  }
}

void conv2d_backward(const float* x, const float* w, const float* dy, float* dx, float* dw,
                     float* db, const ConvGeometry& g) {
  if (conv2d_direct_supported(g))
    conv2d_backward_direct(x, w, dy, dx, dw, db, g);
  else
    conv2d_backward_tiled(x, w, dy, dx, dw, db, g);
}

void conv2d_forward_bf16(const float* x, const float* w, const float* b, float* y,
                         const ConvGeometry& g) {
  if (conv2d_direct_supported(g))
    conv2d_forward_direct_bf16(x, w, b, y, g);
  else
    conv2d_forward(x, w, b, y, g);
}

void conv2d_relu_forward_bf16(const float* x, const float* w, const float* b, float* y,
                              const ConvGeometry& g) {
  if (conv2d_direct_supported(g))
    conv2d_relu_forward_direct_bf16(x, w, b, y, g);
  else
    conv2d_relu_forward(x, w, b, y, g);
}

void conv2d_backward_bf16(const float* x, const float* w, const float* dy, float* dx, float* dw,
                          float* db, const ConvGeometry& g) {
  if (conv2d_direct_supported(g))
    conv2d_backward_direct_bf16(x, w, dy, dx, dw, db, g);
  else
    conv2d_backward(x, w, dy, dx, dw, db, g);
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
