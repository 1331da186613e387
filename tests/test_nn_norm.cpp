// batch_norm2d on maps large enough for the threaded path, against a double-precision oracle.
#include <catch2/catch.hpp>
#include <cmath>
#include <vector>

#include "nn/autograd.h"
#include "nn/ops.h"
#include "nn/rng.h"
#include "nn/threads.h"
#include "tests/gradcheck.h"

using namespace roadfuse::nn;
using roadfuse::nn::testing::random_tensor;

namespace {

struct BnResult {
  std::vector<float> y, dx, dw, db, running_mean, running_var;
};

BnResult run_bn(const Tensor& x_in, const Tensor& w_in, const Tensor& b_in, const Tensor& upstream,
                bool training) {
  Tensor x = x_in.clone(), w = w_in.clone(), b = b_in.clone();
  x.set_requires_grad(true);
  w.set_requires_grad(true);
  b.set_requires_grad(true);
  const int64_t C = x.size(1);
  Tensor rm = Tensor::zeros({C}), rv = Tensor::zeros({C});
  for (int64_t c = 0; c < C; ++c) {
    rm.data()[c] = 0.1f * static_cast<float>(c);
    rv.data()[c] = 1.0f + 0.5f * static_cast<float>(c);
  }
  const Tensor y = batch_norm2d(x, w, b, rm, rv, training);
  sum(mul(y, upstream)).backward();
  auto copy = [](const Tensor& t, const float* p) { return std::vector<float>(p, p + t.numel()); };
  return {copy(y, y.data()), copy(x, x.grad()),           copy(w, w.grad()),
          copy(b, b.grad()), copy(rm, rm.data()),         copy(rv, rv.data())};
}

// The textbook formulas in double, element by element.
BnResult oracle(const Tensor& x, const Tensor& w, const Tensor& b, const Tensor& g, bool training) {
  const int64_t N = x.size(0), C = x.size(1), P = x.size(2) * x.size(3), M = N * P;
  BnResult r;
  r.y.resize(x.numel());
  r.dx.resize(x.numel());
  r.dw.resize(C);
  r.db.resize(C);
  r.running_mean.resize(C);
  r.running_var.resize(C);
  auto at = [&](int64_t n, int64_t c, int64_t p) { return (n * C + c) * P + p; };
  for (int64_t c = 0; c < C; ++c) {
    const double rm0 = 0.1 * c, rv0 = 1.0 + 0.5 * c;
    double mu = 0, var = 0;
    for (int64_t n = 0; n < N; ++n)
      for (int64_t p = 0; p < P; ++p) mu += x.data()[at(n, c, p)];
    mu /= M;
    for (int64_t n = 0; n < N; ++n)
      for (int64_t p = 0; p < P; ++p) var += std::pow(x.data()[at(n, c, p)] - mu, 2);
    var /= M;
    if (!training) {
      mu = rm0;
      var = rv0;
    }
    r.running_mean[c] = static_cast<float>(training ? 0.9 * rm0 + 0.1 * mu : rm0);
    r.running_var[c] = static_cast<float>(training ? 0.9 * rv0 + 0.1 * var * M / (M - 1) : rv0);
    const double is = 1.0 / std::sqrt(var + 1e-5), wc = w.data()[c];
    double sg = 0, sgx = 0;
    for (int64_t n = 0; n < N; ++n)
      for (int64_t p = 0; p < P; ++p) {
        const int64_t i = at(n, c, p);
        const double xhat = (x.data()[i] - mu) * is;
        r.y[i] = static_cast<float>(xhat * wc + b.data()[c]);
        sg += g.data()[i];
        sgx += g.data()[i] * xhat;
      }
    r.db[c] = static_cast<float>(sg);
    r.dw[c] = static_cast<float>(sgx);
    for (int64_t n = 0; n < N; ++n)
      for (int64_t p = 0; p < P; ++p) {
        const int64_t i = at(n, c, p);
        const double xhat = (x.data()[i] - mu) * is;
        const double d = training ? g.data()[i] - sg / M - xhat * sgx / M : g.data()[i];
        r.dx[i] = static_cast<float>(wc * is * d);
      }
  }
  return r;
}

void check_close(const std::vector<float>& got, const std::vector<float>& want, const char* what) {
  REQUIRE(got.size() == want.size());
  double scale = 0;
  for (float v : want) scale = std::max(scale, std::abs(double{v}));
  double worst = 0;
  for (std::size_t i = 0; i < got.size(); ++i)
    worst = std::max(worst, std::abs(double{got[i]} - want[i]));
  INFO(what << ": max abs error " << worst << " of scale " << scale);
  CHECK(worst <= 2e-5 * std::max(scale, 1.0));
}

}  // namespace

TEST_CASE("nn: batch_norm2d on large maps matches a double oracle and the thread count", "[nn][norm]") {
  Rng rng(31);
  // 4 x 6 x 64 x 80 = 122,880 values: past the threading threshold. An offset mean tests the
  // cancellation in sum(dy * x) - mu * sum(dy).
  const Tensor x = random_tensor({4, 6, 64, 80}, rng, 2.0f, 5.0f);
  const Tensor w = random_tensor({6}, rng, 0.5f, 2.0f);
  const Tensor b = random_tensor({6}, rng, -1.0f, 1.0f);
  const Tensor g = random_tensor({4, 6, 64, 80}, rng, -1.0f, 1.0f);
  const int threads_before = num_threads();
  for (bool training : {true, false}) {
    INFO("training " << training);
    const BnResult want = oracle(x, w, b, g, training);
    set_num_threads(2);
    const BnResult two = run_bn(x, w, b, g, training);
    set_num_threads(1);
    const BnResult one = run_bn(x, w, b, g, training);
    set_num_threads(threads_before);
    check_close(two.y, want.y, "y");
    check_close(two.dx, want.dx, "dx");
    check_close(two.dw, want.dw, "dweight");
    check_close(two.db, want.db, "dbias");
    check_close(two.running_mean, want.running_mean, "running_mean");
    check_close(two.running_var, want.running_var, "running_var");
    // Same numbers whatever the thread count: each channel is summed in one fixed order.
    CHECK(one.y == two.y);
    CHECK(one.dx == two.dx);
    CHECK(one.dw == two.dw);
    CHECK(one.db == two.db);
  }
}
