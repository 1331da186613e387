// Elementwise ops and reductions. Forward assigns; backward adds into the inputs' gradients.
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
