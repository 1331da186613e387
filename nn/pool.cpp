// max_pool2d: floor mode, no padding. The forward keeps, for every output, the flat index of its
// maximum within the input plane; backward routes each output gradient to that one pixel.
#include <omp.h>

#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "nn/autograd.h"
#include "nn/ops.h"
#include "nn/threads.h"

namespace roadfuse::nn {

Tensor max_pool2d(const Tensor& input, int kernel, int stride) {
  if (!input.defined() || input.rank() != 4)
    throw std::invalid_argument("max_pool2d: input must be 4-D NCHW, got " +
                                (input.defined() ? shape_str(input.shape()) : "undefined"));
  if (kernel < 1)
    throw std::invalid_argument("max_pool2d: kernel must be >= 1, got " + std::to_string(kernel));
  if (stride < 0)
    throw std::invalid_argument("max_pool2d: stride must be >= 0, got " + std::to_string(stride));
  if (stride == 0) stride = kernel;
  const int64_t N = input.size(0), C = input.size(1), H = input.size(2), W = input.size(3);
  if (H < kernel || W < kernel)
    throw std::invalid_argument("max_pool2d: input " + shape_str(input.shape()) +
                                " is smaller than the kernel " + std::to_string(kernel));
  const int64_t OH = (H - kernel) / stride + 1;
  const int64_t OW = (W - kernel) / stride + 1;

  Tensor output = Tensor::empty({N, C, OH, OW});
  const bool recording = autograd::should_record({&input});
  // argmax[plane * OH*OW + q] = index within the H*W plane of the max of output q.
  auto argmax = std::make_shared<std::vector<int32_t>>(recording ? N * C * OH * OW : 0);
  const float* x = input.data();
  float* y = output.data();
  const int64_t planes = N * C;
  const int threads = threads_for(planes * OH * OW, kParallelElements);
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int64_t plane = 0; plane < planes; ++plane) {
    const float* in = x + plane * H * W;
    float* out = y + plane * OH * OW;
    for (int64_t oy = 0; oy < OH; ++oy)
      for (int64_t ox = 0; ox < OW; ++ox) {
        int64_t best = oy * stride * W + ox * stride;
        for (int ky = 0; ky < kernel; ++ky)
          for (int kx = 0; kx < kernel; ++kx) {
            const int64_t at = (oy * stride + ky) * W + ox * stride + kx;
            // Strictly greater: on ties the first in scan order wins, as PyTorch.
            if (in[at] > in[best]) best = at;
          }
        out[oy * OW + ox] = in[best];
        if (recording)
          (*argmax)[static_cast<std::size_t>(plane * OH * OW + oy * OW + ox)] =
              static_cast<int32_t>(best);
      }
  }
  if (recording) {
    autograd::record(output, [input = input, output, argmax, planes, H, W, OH, OW]() mutable {
      const float* dy = output.grad();
      float* dx = input.grad();
      const int grad_threads = threads_for(planes * OH * OW, kParallelElements);
#pragma omp parallel for schedule(static) num_threads(grad_threads) if (grad_threads > 1)
      for (int64_t plane = 0; plane < planes; ++plane)
        for (int64_t q = 0; q < OH * OW; ++q)
          dx[plane * H * W + (*argmax)[static_cast<std::size_t>(plane * OH * OW + q)]] +=
              dy[plane * OH * OW + q];
    });
  }
  return output;
}

Tensor global_avg_pool2d(const Tensor& input) {
  if (!input.defined() || input.rank() != 4 || input.size(2) * input.size(3) == 0)
    throw std::invalid_argument("global_avg_pool2d: input must be 4-D NCHW with H, W > 0, got " +
                                (input.defined() ? shape_str(input.shape()) : "undefined"));
  const int64_t planes = input.size(0) * input.size(1), HW = input.size(2) * input.size(3);
  Tensor output = Tensor::empty({input.size(0), input.size(1), 1, 1});
  const float* in = input.data();
  float* out = output.data();
  const int threads = threads_for(planes * HW, kParallelElements);
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int64_t plane = 0; plane < planes; ++plane) {
    double total = 0.0;
    for (int64_t p = 0; p < HW; ++p) total += in[plane * HW + p];
    out[plane] = static_cast<float>(total / static_cast<double>(HW));
  }
  if (autograd::should_record({&input})) {
    autograd::record(output, [input = input, output, planes, HW]() mutable {
      const float* dy = output.grad();
      float* dx = input.grad();
      const float inv = 1.0f / static_cast<float>(HW);
      const int grad_threads = threads_for(planes * HW, kParallelElements);
#pragma omp parallel for schedule(static) num_threads(grad_threads) if (grad_threads > 1)
      for (int64_t plane = 0; plane < planes; ++plane)
        for (int64_t p = 0; p < HW; ++p) dx[plane * HW + p] += dy[plane] * inv;
    });
  }
  return output;
}

}  // namespace roadfuse::nn
