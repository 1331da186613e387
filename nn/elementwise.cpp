// Elementwise ops and reductions. Forward assigns; backward adds into the inputs' gradients.
#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "nn/autograd.h"
#include "nn/ops.h"
#include "nn/threads.h"

namespace roadfuse::nn {

namespace {

VecMap grad_map(Tensor& t) { return VecMap(t.grad(), t.numel()); }
ConstVecMap out_grad(const Tensor& t) { return ConstVecMap(t.grad(), t.numel()); }

void require_same_shape(const char* op, const Tensor& a, const Tensor& b) {
  if (a.shape() != b.shape())
    throw std::invalid_argument(std::string(op) + ": shapes differ, " + shape_str(a.shape()) +
                                " vs " + shape_str(b.shape()));
}

// y = f(x) elementwise; dy/dx computed from x and y by `derivative`.
template <class F, class D>
Tensor unary(const Tensor& x, F f, D derivative) {
  Tensor y = Tensor::empty(x.shape());
  const float* xp = x.data();
  float* yp = y.data();
  const int64_t n = x.numel();
  const int threads = threads_for(n, kParallelElements);
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int64_t i = 0; i < n; ++i) yp[i] = f(xp[i]);
  if (autograd::should_record({&x})) {
    autograd::record(y, [x = x, y, derivative]() mutable {
      const float* xv = x.data();
      const float* yv = y.data();
      const float* gy = y.grad();
      float* gx = x.grad();
      const int64_t m = x.numel();
      const int grad_threads = threads_for(m, kParallelElements);
#pragma omp parallel for schedule(static) num_threads(grad_threads) if (grad_threads > 1)
      for (int64_t i = 0; i < m; ++i) gx[i] += gy[i] * derivative(xv[i], yv[i]);
    });
  }
  return y;
}

}  // namespace

Tensor relu(const Tensor& x) {
  return unary(
      x, [](float v) { return v > 0.0f ? v : 0.0f; },
      [](float v, float) { return v > 0.0f ? 1.0f : 0.0f; });
}

Tensor leaky_relu(const Tensor& x, float negative_slope) {
  return unary(
      x, [negative_slope](float v) { return v > 0.0f ? v : v * negative_slope; },
      [negative_slope](float v, float) { return v > 0.0f ? 1.0f : negative_slope; });
}

Tensor sigmoid(const Tensor& x) {
  return unary(
      x,
      [](float v) {
        // Split by sign so exp never overflows.
        if (v >= 0.0f) return 1.0f / (1.0f + std::exp(-v));
        const float e = std::exp(v);
        return e / (1.0f + e);
      },
      [](float, float y) { return y * (1.0f - y); });
}

Tensor tanh(const Tensor& x) {
  return unary(
      x, [](float v) { return std::tanh(v); }, [](float, float y) { return 1.0f - y * y; });
}

Tensor scale(const Tensor& x, float factor) {
  return unary(
      x, [factor](float v) { return v * factor; }, [factor](float, float) { return factor; });
}

Tensor add(const Tensor& a, const Tensor& b) {
  require_same_shape("add", a, b);
  Tensor y = Tensor::empty(a.shape());
  y.vec() = a.vec() + b.vec();
  if (autograd::should_record({&a, &b})) {
    autograd::record(y, [a = a, b = b, y]() mutable {
      if (a.requires_grad()) grad_map(a) += out_grad(y);
      if (b.requires_grad()) grad_map(b) += out_grad(y);
    });
  }
  return y;
}

Tensor mul(const Tensor& a, const Tensor& b) {
  require_same_shape("mul", a, b);
  Tensor y = Tensor::empty(a.shape());
  y.vec() = a.vec().cwiseProduct(b.vec());
  if (autograd::should_record({&a, &b})) {
    autograd::record(y, [a = a, b = b, y]() mutable {
      if (a.requires_grad()) grad_map(a) += out_grad(y).cwiseProduct(b.vec());
      if (b.requires_grad()) grad_map(b) += out_grad(y).cwiseProduct(a.vec());
    });
  }
  return y;
}

Tensor mul_broadcast(const Tensor& x, const Tensor& s) {
  if (!x.defined() || !s.defined() || x.rank() != 4 || s.rank() != 4)
    throw std::invalid_argument("mul_broadcast: expected 4-D x and s, got " +
                                (x.defined() ? shape_str(x.shape()) : "undefined") + " and " +
                                (s.defined() ? shape_str(s.shape()) : "undefined"));
  for (int d = 0; d < 4; ++d)
    if (s.size(d) != 1 && s.size(d) != x.size(d))
      throw std::invalid_argument("mul_broadcast: s " + shape_str(s.shape()) +
                                  " does not broadcast to x " + shape_str(x.shape()) + " (dim " +
                                  std::to_string(d) + " must be 1 or " + std::to_string(x.size(d)) +
                                  ")");
  const int64_t N = x.size(0), C = x.size(1), H = x.size(2), W = x.size(3);
  // Strides of s over x's index space: 0 along a broadcast dim.
  const int64_t sw = s.size(3) == 1 ? 0 : 1;
  const int64_t sh = s.size(2) == 1 ? 0 : s.size(3);
  const int64_t sc = s.size(1) == 1 ? 0 : s.size(2) * s.size(3);
  const int64_t sn = s.size(0) == 1 ? 0 : s.size(1) * s.size(2) * s.size(3);
  Tensor y = Tensor::empty(x.shape());
  {
    const float* xp = x.data();
    const float* sp = s.data();
    float* yp = y.data();
    const int threads = threads_for(x.numel(), kParallelElements);
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
    for (int64_t plane = 0; plane < N * C; ++plane) {
      const int64_t n = plane / C, c = plane % C;
      const float* xr = xp + plane * H * W;
      float* yr = yp + plane * H * W;
      const float* sr = sp + n * sn + c * sc;
      for (int64_t h = 0; h < H; ++h)
        for (int64_t w = 0; w < W; ++w) yr[h * W + w] = xr[h * W + w] * sr[h * sh + w * sw];
    }
  }
  if (autograd::should_record({&x, &s})) {
    autograd::record(y, [x = x, s = s, y, N, C, H, W, sn, sc, sh, sw]() mutable {
      const float* gy = y.grad();
      const int threads = threads_for(x.numel(), kParallelElements);
      if (x.requires_grad()) {
        const float* sp = s.data();
        float* gx = x.grad();
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
        for (int64_t plane = 0; plane < N * C; ++plane) {
          const int64_t n = plane / C, c = plane % C;
          const float* sr = sp + n * sn + c * sc;
          for (int64_t h = 0; h < H; ++h)
            for (int64_t w = 0; w < W; ++w)
              gx[plane * H * W + h * W + w] += gy[plane * H * W + h * W + w] * sr[h * sh + w * sw];
        }
      }
      if (s.requires_grad()) {
        // Each image's entries of ds are summed by one thread, over c, h, w in order; an s shared
        // by all images (sn == 0) is summed serially.
        const float* xp = x.data();
        float* gs = s.grad();
        const int image_threads = sn == 0 ? 1 : threads;
#pragma omp parallel for schedule(static) num_threads(image_threads) if (image_threads > 1)
        for (int64_t n = 0; n < N; ++n)
          for (int64_t c = 0; c < C; ++c) {
            const int64_t plane = n * C + c;
            float* gr = gs + n * sn + c * sc;
            for (int64_t h = 0; h < H; ++h)
              for (int64_t w = 0; w < W; ++w)
                gr[h * sh + w * sw] += gy[plane * H * W + h * W + w] * xp[plane * H * W + h * W + w];
          }
      }
    });
  }
  return y;
}

Tensor softmax_channels(const Tensor& x) {
  if (!x.defined() || x.rank() != 4)
    throw std::invalid_argument("softmax_channels: expected a 4-D tensor, got " +
                                (x.defined() ? shape_str(x.shape()) : "undefined"));
  const int64_t N = x.size(0), C = x.size(1), HW = x.size(2) * x.size(3);
  Tensor y = Tensor::empty(x.shape());
  const float* xp = x.data();
  float* yp = y.data();
  for (int64_t n = 0; n < N; ++n) {
    const float* xi = xp + n * C * HW;
    float* yi = yp + n * C * HW;
    for (int64_t p = 0; p < HW; ++p) {
      float top = xi[p];
      for (int64_t c = 1; c < C; ++c) top = std::max(top, xi[c * HW + p]);
      float total = 0.0f;
      for (int64_t c = 0; c < C; ++c) total += (yi[c * HW + p] = std::exp(xi[c * HW + p] - top));
      for (int64_t c = 0; c < C; ++c) yi[c * HW + p] /= total;
    }
  }
  if (autograd::should_record({&x})) {
    autograd::record(y, [x = x, y, N, C, HW]() mutable {
      // dx_c = y_c * (g_c - sum_k g_k y_k)
      const float* yv = y.data();
      const float* gy = y.grad();
      float* gx = x.grad();
      for (int64_t n = 0; n < N; ++n)
        for (int64_t p = 0; p < HW; ++p) {
          const int64_t at = n * C * HW + p;
          float inner = 0.0f;
          for (int64_t c = 0; c < C; ++c) inner += gy[at + c * HW] * yv[at + c * HW];
          for (int64_t c = 0; c < C; ++c)
            gx[at + c * HW] += yv[at + c * HW] * (gy[at + c * HW] - inner);
        }
    });
  }
  return y;
}

Tensor sum(const Tensor& x) {
  double total = 0.0;  // accumulate in double: a 4x1x128x416 sum loses digits in float
  const float* p = x.data();
  for (int64_t i = 0; i < x.numel(); ++i) total += p[i];
  Tensor y = Tensor::scalar(static_cast<float>(total));
  if (autograd::should_record({&x})) {
    autograd::record(y, [x = x, y]() mutable { grad_map(x).array() += y.grad()[0]; });
  }
  return y;
}

Tensor mean(const Tensor& x) {
  if (x.numel() == 0) throw std::invalid_argument("mean of an empty tensor");
  return scale(sum(x), 1.0f / static_cast<float>(x.numel()));
}

}  // namespace roadfuse::nn
