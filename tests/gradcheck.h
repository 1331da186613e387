#pragma once
// One generic finite-difference gradient checker for every op, in the manner of dlib's
// test_layer: a random upstream gradient g, the scalar f = <op(inputs), g> (summed in double),
// and central differences on every checked input compared with what backward produced.
//
// Because backward *adds* into .grad, a forgotten entry cannot be caught by poison-filling the
// gradient; instead the checker runs backward twice and requires the gradient to have exactly
// doubled (catches "=" instead of "+=", and stale state), and requires every checked input to
// have received a gradient at all.
#include <algorithm>
#include <cmath>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

#include "nn/autograd.h"
#include "nn/rng.h"
#include "nn/tensor.h"
#include "tests/test_helpers.h"

namespace roadfuse::nn::testing {

using OpFunction = std::function<Tensor(const std::vector<Tensor>&)>;

struct GradcheckOptions {
  double eps = 1e-2;           // central-difference step (inputs are float32)
  double tolerance = 1e-2;     // ||analytic - numeric|| / max(||analytic||, ||numeric||)
  double element_rtol = 3e-2;  // per element: |a - n| <= rtol * max(|a|, |n|) + atol * scale,
  double element_atol = 3e-3;  //   scale = the largest |n| of that input
  std::vector<bool> checked;   // which inputs are differentiated (empty: all)
  uint64_t seed = 1234;        // for the upstream gradient
};

struct GradcheckResult {
  bool ok = true;
  double worst_relative_error = 0.0;  // the largest norm-wise error over the inputs
  std::string message;
};

// Random values in [lo, hi).
using roadfuse::test::random_tensor;

// Values with lo <= |v| < hi and a random sign: keeps inputs away from the kink of relu at 0.
inline Tensor random_away_from_zero(const Shape& shape, Rng& rng, float lo = 0.1f,
                                    float hi = 1.0f) {
  Tensor t = Tensor::empty(shape);
  for (int64_t i = 0; i < t.numel(); ++i)
    t.data()[i] = (rng.below(2) ? 1.0f : -1.0f) * rng.uniform(lo, hi);
  return t;
}

// Distinct values spaced `gap` apart in a random order: no ties in any pooling window, and a
// perturbation smaller than gap/2 never changes an argmax.
inline Tensor random_distinct(const Shape& shape, Rng& rng, float gap = 0.05f) {
  Tensor t = Tensor::empty(shape);
  const int64_t n = t.numel();
  std::vector<int64_t> order(static_cast<std::size_t>(n));
  for (int64_t i = 0; i < n; ++i) order[static_cast<std::size_t>(i)] = i;
  for (int64_t i = n - 1; i > 0; --i)  // Fisher-Yates with our own Rng
    std::swap(order[static_cast<std::size_t>(i)], order[rng.below(static_cast<uint32_t>(i + 1))]);
  for (int64_t i = 0; i < n; ++i)
    t.data()[i] = gap * (static_cast<float>(order[static_cast<std::size_t>(i)]) - 0.5f * n);
  return t;
}

// <y, g> as a scalar on the tape, independent of the ops under test.
inline Tensor dot_with_constant(const Tensor& y, const Tensor& g) {
  double total = 0.0;
  for (int64_t i = 0; i < y.numel(); ++i) total += double{y.data()[i]} * g.data()[i];
  Tensor root = Tensor::scalar(static_cast<float>(total));
  if (autograd::should_record({&y})) {
    autograd::record(root, [y = y, g = g, root]() mutable {
      const float upstream = root.grad()[0];
      float* dy = y.grad();
      for (int64_t i = 0; i < y.numel(); ++i) dy[i] += upstream * g.data()[i];
    });
  }
  return root;
}

inline double dot_in_double(const Tensor& y, const Tensor& g) {
  double total = 0.0;
  for (int64_t i = 0; i < y.numel(); ++i) total += double{y.data()[i]} * g.data()[i];
  return total;
}

inline GradcheckResult gradcheck(const OpFunction& op, std::vector<Tensor> inputs,
                                 const GradcheckOptions& options = {}) {
  GradcheckResult result;
  std::ostringstream report;
  auto fail = [&](const std::string& why) {
    result.ok = false;
    report << why << "\n";
  };
  auto is_checked = [&](std::size_t i) {
    return options.checked.empty() || (i < options.checked.size() && options.checked[i]);
  };
  for (std::size_t i = 0; i < inputs.size(); ++i) {
    inputs[i].set_requires_grad(is_checked(i));
    inputs[i].zero_grad();
  }
  autograd::clear_tape();

  // The upstream gradient, shaped like the output.
  Tensor g;
  {
    NoGradGuard no_grad;
    const Tensor probe = op(inputs);
    Rng rng(options.seed);
    g = random_tensor(probe.shape(), rng);
  }

  // Analytic gradients, twice: the second pass must add exactly as much again.
  std::vector<Tensor> analytic(inputs.size());
  for (int pass = 0; pass < 2; ++pass) {
    dot_with_constant(op(inputs), g).backward();
    for (std::size_t i = 0; i < inputs.size(); ++i) {
      if (!is_checked(i)) continue;
      if (!inputs[i].has_grad()) {
        fail("input " + std::to_string(i) + ": backward wrote no gradient");
        continue;
      }
      if (pass == 0) {
        analytic[i] = inputs[i].grad_tensor();
        continue;
      }
      const Tensor twice = inputs[i].grad_tensor();
      double worst = 0.0, largest = 1e-12;
      for (int64_t k = 0; k < twice.numel(); ++k) {
        worst = std::max(worst, std::abs(double{twice.data()[k]} - 2.0 * analytic[i].data()[k]));
        largest = std::max(largest, std::abs(double{analytic[i].data()[k]}));
      }
      if (worst > 1e-4 * largest) {
        std::ostringstream os;
        os << "input " << i << ": a second backward did not add the same gradient again "
           << "(max |g2 - 2 g1| = " << worst << ", max |g1| = " << largest << ")";
        fail(os.str());
      }
    }
  }
  for (Tensor& t : inputs) t.zero_grad();

  // Numerical gradients by central differences, without a tape.
  NoGradGuard no_grad;
  for (std::size_t i = 0; i < inputs.size(); ++i) {
    if (!is_checked(i) || !analytic[i].defined()) continue;
    Tensor& x = inputs[i];
    Tensor numeric = Tensor::empty(x.shape());
    for (int64_t k = 0; k < x.numel(); ++k) {
      const float original = x.data()[k];
      x.data()[k] = static_cast<float>(original + options.eps);
      const double plus = dot_in_double(op(inputs), g);
      x.data()[k] = static_cast<float>(original - options.eps);
      const double minus = dot_in_double(op(inputs), g);
      x.data()[k] = original;
      numeric.data()[k] = static_cast<float>((plus - minus) / (2.0 * options.eps));
    }
    const Tensor& a = analytic[i];
    double diff2 = 0.0, a2 = 0.0, n2 = 0.0, scale = 0.0;
    for (int64_t k = 0; k < x.numel(); ++k) {
      const double av = a.data()[k], nv = numeric.data()[k];
      diff2 += (av - nv) * (av - nv);
      a2 += av * av;
      n2 += nv * nv;
      scale = std::max(scale, std::abs(nv));
    }
    const double denominator = std::max(std::sqrt(std::max(a2, n2)), 1e-12);
    const double relative = std::sqrt(diff2) / denominator;
    result.worst_relative_error = std::max(result.worst_relative_error, relative);
    if (std::sqrt(std::max(a2, n2)) < 1e-9) {
      fail("input " + std::to_string(i) + ": gradient is identically zero, nothing was checked");
      continue;
    }
    if (relative > options.tolerance) {
      std::ostringstream os;
      os << "input " << i << " " << shape_str(x.shape()) << ": norm-wise relative error "
         << relative << " > " << options.tolerance;
      fail(os.str());
    }
    int64_t bad = 0, worst_k = -1;
    double worst_excess = 0.0;
    for (int64_t k = 0; k < x.numel(); ++k) {
      const double av = a.data()[k], nv = numeric.data()[k];
      const double allowed = options.element_rtol * std::max(std::abs(av), std::abs(nv)) +
                             options.element_atol * scale;
      const double excess = std::abs(av - nv) / std::max(allowed, 1e-30);
      if (excess > 1.0) ++bad;
      if (excess > worst_excess) {
        worst_excess = excess;
        worst_k = k;
      }
    }
    if (bad > 0) {
      std::ostringstream os;
      os << "input " << i << " " << shape_str(x.shape()) << ": " << bad
         << " elements out of tolerance; worst at flat index " << worst_k << ": analytic "
         << a.data()[worst_k] << ", numeric " << numeric.data()[worst_k];
      fail(os.str());
    }
  }
  std::ostringstream summary;
  summary << "worst norm-wise relative error " << result.worst_relative_error;
  if (!result.ok) summary << "\n" << report.str();
  result.message = summary.str();
  return result;
}

}  // namespace roadfuse::nn::testing
