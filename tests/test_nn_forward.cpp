// Forward values of the ops against numbers computed independently: by hand, by naive loops in
// double written here, or by identities (transposed conv is the adjoint of conv).
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <string>
#include <tuple>
#include <vector>

#include "nn/autograd.h"
#include "nn/conv_kernels.h"
#include "nn/layers.h"
#include "nn/ops.h"
#include "nn/rng.h"
#include "nn/threads.h"
#include "tests/gradcheck.h"

using namespace roadfuse::nn;
using roadfuse::nn::testing::random_distinct;
using roadfuse::nn::testing::random_tensor;

namespace {

// conv2d by its definition, in double.
std::vector<double> naive_conv2d(const Tensor& x, const Tensor& w, const Tensor& b, int stride,
                                 int padding, int dilation, int64_t OH, int64_t OW) {
  const int64_t N = x.size(0), C = x.size(1), H = x.size(2), W = x.size(3);
  const int64_t O = w.size(0), K = w.size(2);
  std::vector<double> y(static_cast<std::size_t>(N * O * OH * OW));
  for (int64_t n = 0; n < N; ++n)
    for (int64_t o = 0; o < O; ++o)
      for (int64_t oy = 0; oy < OH; ++oy)
        for (int64_t ox = 0; ox < OW; ++ox) {
          double acc = b.defined() ? b.at({o}) : 0.0;
          for (int64_t c = 0; c < C; ++c)
            for (int64_t ki = 0; ki < K; ++ki)
              for (int64_t kj = 0; kj < K; ++kj) {
                const int64_t iy = oy * stride - padding + ki * dilation;
                const int64_t ix = ox * stride - padding + kj * dilation;
                if (iy < 0 || iy >= H || ix < 0 || ix >= W) continue;
                acc += double{x.at({n, c, iy, ix})} * w.at({o, c, ki, kj});
              }
          y[static_cast<std::size_t>(((n * O + o) * OH + oy) * OW + ox)] = acc;
        }
  return y;
}

double dot(const Tensor& a, const Tensor& b) {
  REQUIRE(a.numel() == b.numel());
  double total = 0.0;
  for (int64_t i = 0; i < a.numel(); ++i) total += double{a.data()[i]} * b.data()[i];
  return total;
}

double sigmoid_double(double z) { return 1.0 / (1.0 + std::exp(-z)); }

}  // namespace

TEST_CASE("nn: conv2d of a tiny input by hand", "[nn][conv]") {
  // 3x3 input 1..9, 3x3 kernel of ones, padding 1: each output is the sum of its neighbourhood.
  const Tensor x = Tensor::from_vector({1, 1, 3, 3}, {1, 2, 3, 4, 5, 6, 7, 8, 9});
  const Tensor w = Tensor::ones({1, 1, 3, 3});
  const Tensor b = Tensor::from_vector({1}, {0.5f});
  const Tensor y = conv2d(x, w, b, {1, 1, 1});
  REQUIRE(y.shape() == Shape{1, 1, 3, 3});
  const std::vector<float> expected = {12.5f, 21.5f, 16.5f, 27.5f, 45.5f,
                                       33.5f, 24.5f, 39.5f, 28.5f};
  CHECK(y.to_vector() == expected);
  // Stride 2 keeps the corners.
  const Tensor strided = conv2d(x, w, Tensor(), {2, 1, 1});
  CHECK(strided.to_vector() == std::vector<float>{12, 16, 24, 28});
}

TEST_CASE("nn: conv output sizes (PyTorch's values)", "[nn][conv]") {
  CHECK(conv_output_size(7, 3, {.stride = 2, .padding = 1}) == 4);
  CHECK(conv_output_size(10, 3, {.padding = 2, .dilation = 2}) == 10);
  CHECK(conv_output_size(13, 5, {.stride = 2, .padding = 2}) == 7);
  CHECK(conv_output_size(128, 1) == 128);
  CHECK(conv_output_size(2, 3) == 0);  // too small: the caller checks
  CHECK(conv_transpose_output_size(8, 2, {.stride = 2}) == 16);
  CHECK(conv_transpose_output_size(4, 3, {.stride = 2, .padding = 1, .output_padding = 1}) == 8);
  CHECK(conv_transpose_output_size(5, 4, {.stride = 2, .padding = 1}) == 10);
  CHECK(conv_transpose_output_size(5, 3, {.dilation = 2}) == 9);
}

TEST_CASE("nn: conv2d and the reference kernel match a naive loop", "[nn][conv]") {
  struct Geometry {
    int N, C, H, W, O, K, stride, padding, dilation;
    bool bias;
  };
  const std::vector<Geometry> table = {
      {1, 1, 5, 5, 1, 3, 1, 0, 1, true},  {2, 3, 7, 9, 4, 3, 1, 1, 1, true},
      {2, 3, 9, 8, 2, 3, 2, 1, 1, false}, {1, 2, 10, 7, 3, 3, 1, 2, 2, true},
      {3, 4, 6, 5, 2, 1, 1, 0, 1, true},  {1, 2, 13, 11, 2, 5, 2, 2, 1, true},
      {2, 2, 8, 8, 3, 2, 2, 0, 1, true},  {1, 3, 12, 9, 2, 3, 3, 1, 2, false},
  };
  Rng rng(21);
  for (const Geometry& t : table) {
    const Tensor x = random_tensor({t.N, t.C, t.H, t.W}, rng);
    const Tensor w = random_tensor({t.O, t.C, t.K, t.K}, rng);
    const Tensor b = t.bias ? random_tensor({t.O}, rng) : Tensor();
    const Tensor y = conv2d(x, w, b, {t.stride, t.padding, t.dilation});
    const Conv2dOptions o{t.stride, t.padding, t.dilation};
    const int64_t OH = conv_output_size(t.H, t.K, o);
    const int64_t OW = conv_output_size(t.W, t.K, o);
    REQUIRE(y.shape() == Shape{t.N, t.O, OH, OW});
    const auto expected = naive_conv2d(x, w, b, t.stride, t.padding, t.dilation, OH, OW);

    ConvGeometry g{t.N,
                   t.C,
                   t.H,
                   t.W,
                   t.O,
                   t.K,
                   t.stride,
                   t.padding,
                   t.dilation,
                   0,
                   static_cast<int>(OH),
                   static_cast<int>(OW)};
    Tensor reference = Tensor::full(y.shape(), 123.0f);  // must be overwritten
    conv2d_forward_reference(x.data(), w.data(), b.defined() ? b.data() : nullptr, reference.data(),
                             g);
    double worst = 0.0;
    for (std::size_t i = 0; i < expected.size(); ++i) {
      worst = std::max(worst, std::abs(y.data()[i] - expected[i]));
      worst = std::max(worst, std::abs(reference.data()[i] - expected[i]));
    }
    INFO("geometry K=" << t.K << " stride " << t.stride << " padding " << t.padding << " dilation "
                       << t.dilation);
    CHECK(worst < 1e-5);
  }
}

TEST_CASE("nn: conv_transpose2d is the adjoint of conv2d", "[nn][conv]") {
  // <conv2d(x, w), y> == <x, conv_transpose2d(y, w)> with the same weight tensor: OIHW for the
  // conv from C to O channels is IOHW for the transposed conv from O back to C.
  struct Geometry {
    int N, C, H, W, O, K, stride, padding, dilation;
  };
  const std::vector<Geometry> table = {
      {1, 2, 8, 8, 3, 2, 2, 0, 1},   {2, 3, 7, 9, 2, 3, 2, 1, 1}, {1, 2, 9, 10, 2, 3, 1, 1, 1},
      {2, 2, 9, 7, 3, 4, 2, 1, 1},   {1, 3, 8, 9, 2, 3, 1, 2, 2}, {1, 2, 5, 4, 3, 1, 1, 0, 1},
      {1, 2, 10, 13, 2, 3, 3, 0, 1},
  };
  Rng rng(22);
  for (const Geometry& t : table) {
    const Tensor x = random_tensor({t.N, t.C, t.H, t.W}, rng);
    const Tensor w = random_tensor({t.O, t.C, t.K, t.K}, rng);
    const Tensor conv = conv2d(x, w, Tensor(), {t.stride, t.padding, t.dilation});
    const Tensor y = random_tensor(conv.shape(), rng);
    // The rows a strided conv skips at the bottom/right come back as output_padding.
    const int span = t.dilation * (t.K - 1) + 1;
    const int output_padding = (t.H + 2 * t.padding - span) % t.stride;
    REQUIRE((t.W + 2 * t.padding - span) % t.stride == output_padding);
    const Tensor back =
        conv_transpose2d(y, w, Tensor(), {t.stride, t.padding, output_padding, t.dilation});
    REQUIRE(back.shape() == x.shape());
    const double lhs = dot(conv, y), rhs = dot(x, back);
    INFO("K=" << t.K << " stride " << t.stride << " padding " << t.padding);
    CHECK(std::abs(lhs - rhs) < 1e-4 * std::max(1.0, std::abs(lhs)));
  }
}

TEST_CASE("nn: conv_transpose2d stride 2 by hand", "[nn][conv]") {
  // Each input pixel stamps a scaled copy of the 2x2 kernel into its own 2x2 output block.
  const Tensor x = Tensor::from_vector({1, 1, 2, 2}, {1, 2, 3, 4});
  const Tensor w = Tensor::from_vector({1, 1, 2, 2}, {1, 10, 100, 1000});
  const Tensor b = Tensor::from_vector({1}, {0.25f});
  const Tensor y = conv_transpose2d(x, w, b, {2, 0, 0, 1});
  REQUIRE(y.shape() == Shape{1, 1, 4, 4});
  const std::vector<float> expected = {1, 10, 2, 20, 100, 1000, 200, 2000,
                                       3, 30, 4, 40, 300, 3000, 400, 4000};
  for (std::size_t i = 0; i < expected.size(); ++i) CHECK(y.data()[i] == expected[i] + 0.25f);
  // output_padding adds a row and a column that only the bias reaches.
  const Tensor padded = conv_transpose2d(x, w, b, {2, 0, 1, 1});
  REQUIRE(padded.shape() == Shape{1, 1, 5, 5});
  CHECK(padded.at({0, 0, 4, 4}) == 0.25f);
  CHECK(padded.at({0, 0, 3, 3}) == 4000.25f);
}

TEST_CASE("nn: conv shape errors name the shapes", "[nn][conv]") {
  const Tensor x = Tensor::zeros({1, 3, 5, 5});
  CHECK_THROWS_WITH(conv2d(x, Tensor::zeros({2, 4, 3, 3}), Tensor()),
                    Catch::Contains("3 channels") && Catch::Contains("[2, 4, 3, 3]"));
  CHECK_THROWS_WITH(conv2d(x, Tensor::zeros({2, 3, 3, 3}), Tensor::zeros({3})),
                    Catch::Contains("bias"));
  CHECK_THROWS_WITH(conv2d(x, Tensor::zeros({2, 3, 7, 7}), Tensor()),
                    Catch::Contains("smaller than"));
  CHECK_THROWS_WITH(conv2d(Tensor::zeros({3, 5, 5}), Tensor::zeros({2, 3, 3, 3}), Tensor()),
                    Catch::Contains("4-D"));
  CHECK_THROWS_WITH(conv_transpose2d(x, Tensor::zeros({3, 2, 2, 2}), Tensor(), {2, 0, 2, 1}),
                    Catch::Contains("output_padding"));
  CHECK_THROWS_WITH(conv_transpose2d(x, Tensor::zeros({2, 3, 2, 2}), Tensor()),
                    Catch::Contains("channels"));
}

TEST_CASE("nn: ShapesOnlyGuard skips the convolutions' arithmetic only with gradients off", "[nn][conv]") {
  Rng rng(5);
  const Tensor x = random_tensor({2, 3, 9, 11}, rng, 0.5f, 1.0f);
  const Tensor w = random_tensor({4, 3, 3, 3}, rng, 0.5f, 1.0f);  // positive: outputs are > 0
  const Tensor wt = random_tensor({3, 5, 2, 2}, rng, 0.5f, 1.0f);
  const Tensor b = random_tensor({4}, rng);
  const auto sum_abs = [](const Tensor& t) {
    double s = 0;
    for (int64_t i = 0; i < t.numel(); ++i) s += std::abs(t.data()[i]);
    return s;
  };
  const Shape conv_shape{2, 4, 9, 11}, transpose_shape{2, 5, 18, 22};
  {
    NoGradGuard no_grad;
    ShapesOnlyGuard shapes_only;
    const Tensor y = conv2d(x, w, b, {1, 1});
    const Tensor yr = conv2d_relu(x, w, b, {1, 1});
    const Tensor yt = conv_transpose2d(x, wt, Tensor(), {2});
    CHECK(y.shape() == conv_shape);
    CHECK(yr.shape() == conv_shape);
    CHECK(yt.shape() == transpose_shape);
    CHECK(sum_abs(y) == 0.0);
    CHECK(sum_abs(yr) == 0.0);
    CHECK(sum_abs(yt) == 0.0);
    // Arguments are still checked.
    CHECK_THROWS_WITH(conv2d(x, Tensor::zeros({2, 4, 3, 3}), Tensor()), Catch::Contains("3 channels"));
  }
  {
    ShapesOnlyGuard shapes_only;  // gradients on: computed as always, so training is unaffected
    CHECK(sum_abs(conv2d(x, w, b, {1, 1})) > 0.0);
    autograd::clear_tape();
  }
  NoGradGuard no_grad;  // the guard is gone: computed again
  CHECK(sum_abs(conv2d(x, w, b, {1, 1})) > 0.0);
  CHECK(sum_abs(conv_transpose2d(x, wt, Tensor(), {2})) > 0.0);
}

TEST_CASE("nn: max_pool2d values and argmax routing", "[nn][pool]") {
  // Two 2x2 windows side by side plus a dropped last column (floor mode).
  Tensor x = Tensor::from_vector({1, 1, 2, 5},
                                 {1, 9, 4, 2, 100,  //
                                  3, 5, 7, 8, 100},
                                 true);
  Tensor y = max_pool2d(x, 2);
  REQUIRE(y.shape() == Shape{1, 1, 1, 2});
  CHECK(y.to_vector() == std::vector<float>{9, 8});
  Tensor upstream = Tensor::from_vector({1, 1, 1, 2}, {2, 3});
  sum(mul(y, upstream)).backward();
  CHECK(x.grad_tensor().to_vector() == std::vector<float>{0, 2, 0, 0, 0, 0, 0, 0, 3, 0});
  // Stride 1 overlapping windows: a shared maximum collects the gradient of both.
  Tensor z = Tensor::from_vector({1, 1, 2, 3}, {1, 9, 2, 3, 4, 5}, true);
  sum(max_pool2d(z, 2, 1)).backward();
  CHECK(z.grad_tensor().to_vector() == std::vector<float>{0, 2, 0, 0, 0, 0});
  CHECK_THROWS_WITH(max_pool2d(Tensor::zeros({1, 1, 1, 4}), 2), Catch::Contains("smaller"));
}

TEST_CASE("nn: attention ops by hand: global_avg_pool2d, mul_broadcast, softmax_channels", "[nn][attention]") {
  Tensor x = Tensor::from_vector({1, 2, 1, 3}, {1, 2, 6,  //
                                                -3, 0, 0});
  CHECK(global_avg_pool2d(x).to_vector() == std::vector<float>{3, -1});
  CHECK(global_avg_pool2d(x).shape() == Shape{1, 2, 1, 1});
  // Channel scale [1, 2, 1, 1] and pixel weight [1, 1, 1, 3].
  CHECK(mul_broadcast(x, Tensor::from_vector({1, 2, 1, 1}, {2, -1})).to_vector() ==
        std::vector<float>{2, 4, 12, 3, 0, 0});
  CHECK(mul_broadcast(x, Tensor::from_vector({1, 1, 1, 3}, {1, 0, 0.5f})).to_vector() ==
        std::vector<float>{1, 0, 3, -3, 0, 0});
  CHECK_THROWS_WITH(mul_broadcast(x, Tensor::zeros({1, 3, 1, 1})), Catch::Contains("dim 1 must be 1 or 2"));
  // Softmax across the 2 channels at each pixel: equal logits give 1/2 each; sums are 1.
  const std::vector<float> p = softmax_channels(x).to_vector();
  CHECK(p[1] == Approx(1 / (1 + std::exp(-2.0f))));
  CHECK(p[4] == Approx(std::exp(-2.0f) / (1 + std::exp(-2.0f))));
  CHECK(p[2] + p[5] == Approx(1.0f));
  // Large logits do not overflow (the max is subtracted first).
  const std::vector<float> big = softmax_channels(Tensor::from_vector({1, 2, 1, 1}, {1000, 999})).to_vector();
  CHECK(big[0] == Approx(1 / (1 + std::exp(-1.0f))));
  CHECK(std::isfinite(big[1]));
}

TEST_CASE("nn: attention ops give the same values and gradients at 1 and 2 threads", "[nn][attention]") {
  Rng rng(77);
  Tensor x = Tensor::empty({4, 16, 32, 40});
  Tensor s = Tensor::empty({4, 1, 32, 40});
  for (int64_t i = 0; i < x.numel(); ++i) x.data()[i] = rng.uniform(-1.0f, 1.0f);
  for (int64_t i = 0; i < s.numel(); ++i) s.data()[i] = rng.uniform(-1.0f, 1.0f);
  // A spatial gate from a softmax over two logit maps, then a channel scale from the pooled map:
  // every op's forward and backward at a size that runs them multi-threaded.
  auto run = [&](int threads) {
    set_num_threads(threads);
    Tensor xa = x.clone().set_requires_grad(true), sa = s.clone().set_requires_grad(true);
    Tensor weights = softmax_channels(concat({sa, scale(sa, -1.0f)}, 1));
    Tensor gated = mul_broadcast(xa, slice_channels(weights, 0, 1));
    Tensor y = mul_broadcast(gated, global_avg_pool2d(xa));
    sum(y).backward();
    return std::make_tuple(y.to_vector(), xa.grad_tensor().to_vector(), sa.grad_tensor().to_vector());
  };
  const int before = num_threads();
  const auto one = run(1);
  const auto two = run(2);
  set_num_threads(before);
  CHECK(std::get<0>(one) == std::get<0>(two));
  CHECK(std::get<1>(one) == std::get<1>(two));
  CHECK(std::get<2>(one) == std::get<2>(two));
}

TEST_CASE("nn: pad2d and crop2d values", "[nn][shape]") {
  const Tensor row = Tensor::from_vector({1, 1, 1, 3}, {1, 2, 3});
  CHECK(pad2d(row, 0, 0, 2, 1, PadMode::Reflect).to_vector() ==
        std::vector<float>{3, 2, 1, 2, 3, 2});
  CHECK(pad2d(row, 0, 0, 2, 1, PadMode::Replicate).to_vector() ==
        std::vector<float>{1, 1, 1, 2, 3, 3});
  CHECK(pad2d(row, 0, 0, 1, 2, PadMode::Zeros, -1.0f).to_vector() ==
        std::vector<float>{-1, 1, 2, 3, -1, -1});
  const Tensor square = Tensor::from_vector({1, 1, 2, 2}, {1, 2, 3, 4});
  const Tensor reflected = pad2d(square, 1, 0, 1, 0, PadMode::Reflect);
  CHECK(reflected.to_vector() == std::vector<float>{4, 3, 4, 2, 1, 2, 4, 3, 4});
  CHECK_THROWS_WITH(pad2d(row, 0, 0, 3, 0, PadMode::Reflect), Catch::Contains("smaller"));
  CHECK_THROWS(pad2d(row, -1, 0, 0, 0));
  // Replicate's backward collects every copy onto the edge pixel.
  Tensor x = Tensor::from_vector({1, 1, 1, 3}, {1, 2, 3}, true);
  sum(pad2d(x, 1, 1, 2, 0, PadMode::Replicate)).backward();
  CHECK(x.grad_tensor().to_vector() == std::vector<float>{9, 3, 3});

  const Tensor grid = Tensor::from_vector({1, 1, 3, 4}, {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11});
  CHECK(crop2d(grid, 1, 1, 2, 2).to_vector() == std::vector<float>{5, 6, 9, 10});
  CHECK_THROWS_WITH(crop2d(grid, 2, 0, 2, 4), Catch::Contains("not inside"));
}

TEST_CASE("nn: concat and slice_channels values", "[nn][shape]") {
  const Tensor a = Tensor::from_vector({2, 1, 1, 2}, {1, 2, 3, 4});
  const Tensor b = Tensor::from_vector({2, 2, 1, 2}, {5, 6, 7, 8, 9, 10, 11, 12});
  const Tensor c = concat({a, b}, 1);
  REQUIRE(c.shape() == Shape{2, 3, 1, 2});
  CHECK(c.to_vector() == std::vector<float>{1, 2, 5, 6, 7, 8, 3, 4, 9, 10, 11, 12});
  CHECK(slice_channels(c, 1, 2).to_vector() == std::vector<float>{5, 6, 9, 10});
  CHECK_THROWS_WITH(concat({a, Tensor::zeros({2, 1, 1, 3})}, 1), Catch::Contains("input 1"));
  CHECK_THROWS(slice_channels(c, 2, 4));
}

TEST_CASE("nn: batch_norm2d statistics and running stats", "[nn][norm]") {
  Rng rng(23);
  const Tensor x = random_tensor({4, 2, 3, 5}, rng, -1.0f, 3.0f);
  const Tensor weight = Tensor::from_vector({2}, {2.0f, 0.5f});
  const Tensor bias = Tensor::from_vector({2}, {1.0f, -1.0f});
  Tensor running_mean = Tensor::from_vector({2}, {0.5f, -0.5f});
  Tensor running_var = Tensor::from_vector({2}, {2.0f, 3.0f});
  const Tensor y = batch_norm2d(x, weight, bias, running_mean, running_var, true);
  const int64_t count = 4 * 15;
  for (int64_t c = 0; c < 2; ++c) {
    double sx = 0.0, sxx = 0.0, sy = 0.0, syy = 0.0;
    for (int64_t n = 0; n < 4; ++n)
      for (int64_t p = 0; p < 15; ++p) {
        const double xv = x.data()[(n * 2 + c) * 15 + p], yv = y.data()[(n * 2 + c) * 15 + p];
        sx += xv;
        sxx += xv * xv;
        sy += yv;
        syy += yv * yv;
      }
    const double mean_x = sx / count, var_x = sxx / count - mean_x * mean_x;
    const double mean_y = sy / count, var_y = syy / count - mean_y * mean_y;
    const double w = weight.at({c}), b = bias.at({c});
    CHECK(mean_y == Approx(b).margin(1e-5));
    CHECK(var_y == Approx(w * w * var_x / (var_x + 1e-5)).epsilon(1e-4));
    const double unbiased = var_x * count / (count - 1);
    CHECK(running_mean.at({c}) == Approx(0.9 * (c == 0 ? 0.5 : -0.5) + 0.1 * mean_x).epsilon(1e-5));
    CHECK(running_var.at({c}) == Approx(0.9 * (c == 0 ? 2.0 : 3.0) + 0.1 * unbiased).epsilon(1e-5));
  }
  // Eval uses the running stats and leaves them alone.
  const float rm = running_mean.at({1}), rv = running_var.at({1});
  const Tensor e = batch_norm2d(x, weight, bias, running_mean, running_var, false);
  CHECK(running_mean.at({1}) == rm);
  const double expected = (x.at({3, 1, 2, 4}) - rm) / std::sqrt(double{rv} + 1e-5) * 0.5 - 1.0;
  CHECK(e.at({3, 1, 2, 4}) == Approx(expected).epsilon(1e-5));
  CHECK_THROWS_WITH(
      batch_norm2d(Tensor::zeros({1, 2, 1, 1}), weight, bias, running_mean, running_var, true),
      Catch::Contains("more than one value"));
}

TEST_CASE("nn: binary_cross_entropy_with_logits against the naive formula", "[nn][loss]") {
  Rng rng(24);
  const Tensor z = random_tensor({2, 1, 3, 4}, rng, -5.0f, 5.0f);
  Tensor t = Tensor::empty(z.shape());
  Tensor valid = Tensor::empty(z.shape());
  for (int64_t i = 0; i < z.numel(); ++i) {
    t.data()[i] = static_cast<float>(rng.below(2));
    valid.data()[i] = i % 3 == 0 ? 0.0f : 1.0f;
  }
  for (float pos_weight : {1.0f, 2.5f}) {
    double total = 0.0, masked = 0.0;
    int masked_count = 0;
    for (int64_t i = 0; i < z.numel(); ++i) {
      const double s = sigmoid_double(z.data()[i]), ti = t.data()[i];
      const double l = -(pos_weight * ti * std::log(s) + (1.0 - ti) * std::log(1.0 - s));
      total += l;
      if (valid.data()[i] != 0.0f) {
        masked += l;
        ++masked_count;
      }
    }
    INFO("pos_weight " << pos_weight);
    CHECK(binary_cross_entropy_with_logits(z, t, Tensor(), pos_weight).item() ==
          Approx(total / z.numel()).epsilon(1e-5));
    CHECK(binary_cross_entropy_with_logits(z, t, valid, pos_weight).item() ==
          Approx(masked / masked_count).epsilon(1e-5));
  }
  // Large logits stay finite: the naive formula would take log(0).
  const Tensor big = Tensor::from_vector({2}, {100.0f, -100.0f});
  const Tensor wrong = Tensor::from_vector({2}, {0.0f, 1.0f});
  CHECK(binary_cross_entropy_with_logits(big, wrong).item() == Approx(100.0));
  CHECK(binary_cross_entropy_with_logits(big, wrong, Tensor(), 3.0f).item() == Approx(200.0));
  CHECK(binary_cross_entropy_with_logits(big, Tensor::from_vector({2}, {1.0f, 0.0f})).item() <
        1e-30);
  CHECK_THROWS_WITH(binary_cross_entropy_with_logits(big, Tensor::zeros({3})),
                    Catch::Contains("target"));
}

TEST_CASE("nn: soft_dice_loss against the naive formula", "[nn][loss]") {
  Rng rng(25);
  const Tensor z = random_tensor({2, 1, 3, 3}, rng, -3.0f, 3.0f);
  Tensor t = Tensor::empty(z.shape());
  Tensor valid = Tensor::empty(z.shape());
  for (int64_t i = 0; i < z.numel(); ++i) {
    t.data()[i] = static_cast<float>(rng.below(2));
    valid.data()[i] = i % 4 == 1 ? 0.0f : 1.0f;
  }
  double pt = 0.0, ps = 0.0, ts = 0.0;
  for (int64_t i = 0; i < z.numel(); ++i) {
    if (valid.data()[i] == 0.0f) continue;
    const double p = sigmoid_double(z.data()[i]);
    pt += p * t.data()[i];
    ps += p;
    ts += t.data()[i];
  }
  CHECK(soft_dice_loss(z, t, valid, 1.0f).item() ==
        Approx(1.0 - (2.0 * pt + 1.0) / (ps + ts + 1.0)).epsilon(1e-5));
  // A perfect, confident prediction has a loss near 0.
  const Tensor target = Tensor::from_vector({4}, {1, 0, 1, 1});
  const Tensor confident = Tensor::from_vector({4}, {30, -30, 30, 30});
  CHECK(soft_dice_loss(confident, target).item() == Approx(0.0).margin(1e-6));
}

TEST_CASE("nn: dropout masks, scales and repeats with the seed", "[nn][norm]") {
  const Tensor x = Tensor::ones({1, 4, 50, 50});
  Rng rng_a(5), rng_b(5);
  const Tensor a = dropout(x, 0.25f, true, rng_a);
  const Tensor b = dropout(x, 0.25f, true, rng_b);
  CHECK(a.to_vector() == b.to_vector());
  int64_t dropped = 0;
  for (float v : a.to_vector()) {
    if (v == 0.0f)
      ++dropped;
    else
      CHECK(v == Approx(1.0f / 0.75f));
  }
  const double fraction = static_cast<double>(dropped) / x.numel();
  CHECK(fraction > 0.23);
  CHECK(fraction < 0.27);
  CHECK(dropout(x, 0.25f, false, rng_a).to_vector() == x.to_vector());
  CHECK_THROWS(dropout(x, 1.5f, true, rng_a));
}

TEST_CASE("nn: module parameter counts, names and init bounds", "[nn][layers]") {
  Rng rng(26);
  Conv2d conv(3, 16, 3, rng, {1, 1, 1});
  CHECK(conv.parameter_count() == 16 * 3 * 9 + 16);
  const auto names = conv.named_parameters();
  REQUIRE(names.size() == 2);
  CHECK(names[0].first == "weight");
  CHECK(names[1].first == "bias");
  CHECK(conv.weight.shape() == Shape{16, 3, 3, 3});
  CHECK(conv.weight.requires_grad());
  auto check_bounds = [](const Tensor& t, double bound) {
    double largest = 0.0, total = 0.0;
    for (float v : t.to_vector()) {
      largest = std::max(largest, double{std::abs(v)});
      total += v;
    }
    CHECK(largest <= bound);
    // Fills the range, not a narrower one, and is centred (looser for a handful of values).
    const bool many = t.numel() >= 100;
    CHECK(largest > (many ? 0.9 : 0.5) * bound);
    CHECK(std::abs(total / t.numel()) < (many ? 0.1 : 0.5) * bound);
  };
  check_bounds(conv.weight, 1.0 / std::sqrt(27.0));
  check_bounds(conv.bias, 1.0 / std::sqrt(27.0));

  // ConvTranspose2d: weight IOHW and fan_in from dim 1 (out channels), as torch.
  ConvTranspose2d up(16, 8, 2, rng, {2, 0, 0, 1});
  CHECK(up.weight.shape() == Shape{16, 8, 2, 2});
  CHECK(up.parameter_count() == 16 * 8 * 4 + 8);
  CHECK(fan_in(up.weight) == 8 * 4);
  check_bounds(up.weight, 1.0 / std::sqrt(32.0));
  check_bounds(up.bias, 1.0 / std::sqrt(32.0));

  Conv2d no_bias(4, 4, 1, rng, {}, false);
  CHECK(no_bias.parameter_count() == 16);
  CHECK_FALSE(no_bias.bias.defined());

  // Same seed, same weights.
  Rng again(26);
  Conv2d twin(3, 16, 3, again, {1, 1, 1});
  CHECK(twin.weight.to_vector() == conv.weight.to_vector());

  BatchNorm2d bn(8);
  CHECK(bn.parameter_count() == 16);
  const auto state = bn.state_dict();
  for (const char* key : {"weight", "bias", "running_mean", "running_var", "num_batches_tracked"})
    CHECK(state.count(key) == 1);
  CHECK(bn.running_var.to_vector() == std::vector<float>(8, 1.0f));
  Rng data_rng(27);
  bn.forward(random_tensor({2, 8, 3, 3}, data_rng));
  bn.forward(random_tensor({2, 8, 3, 3}, data_rng));
  CHECK(bn.num_batches_tracked.item() == 2.0f);
  bn.eval();
  bn.forward(random_tensor({2, 8, 3, 3}, data_rng));
  CHECK(bn.num_batches_tracked.item() == 2.0f);
  autograd::clear_tape();
}

TEST_CASE("nn: kaiming_normal_ has the expected spread", "[nn][layers]") {
  Rng rng(28);
  Tensor w = Tensor::empty({64, 32, 3, 3});
  kaiming_normal_(w, rng);
  double total = 0.0, squares = 0.0;
  for (float v : w.to_vector()) {
    total += v;
    squares += double{v} * v;
  }
  const double n = static_cast<double>(w.numel());
  const double stddev = std::sqrt(squares / n - (total / n) * (total / n));
  CHECK(stddev == Approx(std::sqrt(2.0 / (32 * 9))).epsilon(0.03));
  CHECK(std::abs(total / n) < 0.01);
}

TEST_CASE("nn: a 125x414 input round-trips through four pools and four upsamplings",
          "[nn][shape]") {
  // The thesis input size: pad to 128x416 (divisible by 16), down 4x, up 4x, crop back.
  Rng rng(29);
  Tensor x = random_tensor({1, 2, 125, 414}, rng);
  x.set_requires_grad(true);
  Tensor h = pad2d(x, 0, 3, 0, 2, PadMode::Reflect);
  REQUIRE(h.shape() == Shape{1, 2, 128, 416});
  for (int i = 0; i < 4; ++i) h = max_pool2d(h, 2);
  REQUIRE(h.shape() == Shape{1, 2, 8, 26});
  for (int i = 0; i < 4; ++i) {
    ConvTranspose2d up(2, 2, 2, rng, {2, 0, 0, 1});
    h = up.forward(h);
  }
  REQUIRE(h.shape() == Shape{1, 2, 128, 416});
  const Tensor y = crop2d(h, 0, 0, 125, 414);
  REQUIRE(y.shape() == x.shape());
  sum(y).backward();
  REQUIRE(x.has_grad());
  // Every 16x16 block of the padded input routes its gradient to exactly one pixel per
  // channel, and the reflected rows/columns reach back into x, so some of x gets gradient.
  int64_t nonzero = 0;
  for (float g : x.grad_tensor().to_vector()) nonzero += g != 0.0f;
  CHECK(nonzero > 0);
  CHECK(nonzero <= 2 * 8 * 26);
}

TEST_CASE("nn: reference conv kernels on a multi-threaded size", "[nn][conv]") {
  // Large enough for the batch loop to run in parallel. Forward against the naive loop; the
  // backward against the adjoint identities <x', dx> = <conv(x'), dy>, <w', dw> = <conv_w'(x), dy>
  // and db = sum(dy); and two runs must agree bit for bit.
  const int previous_threads = num_threads();
  set_num_threads(2);
  Rng rng(30);
  ConvGeometry g{3, 6, 21, 19, 5, 3, 2, 1, 1, 0, 11, 10};
  const Tensor x = random_tensor({g.N, g.C, g.H, g.W}, rng);
  const Tensor w = random_tensor({g.O, g.C, g.K, g.K}, rng);
  const Tensor b = random_tensor({g.O}, rng);
  Tensor y = Tensor::empty({g.N, g.O, g.OH, g.OW});
  conv2d_forward_reference(x.data(), w.data(), b.data(), y.data(), g);
  const auto expected = naive_conv2d(x, w, b, g.stride, g.padding, g.dilation, g.OH, g.OW);
  double worst = 0.0;
  for (std::size_t i = 0; i < expected.size(); ++i)
    worst = std::max(worst, std::abs(y.data()[i] - expected[i]));
  CHECK(worst < 1e-5);

  const Tensor dy = random_tensor(y.shape(), rng);
  auto backward = [&](Tensor& dx, Tensor& dw, Tensor& db) {
    dx = Tensor::zeros(x.shape());
    dw = Tensor::zeros(w.shape());
    db = Tensor::zeros(b.shape());
    conv2d_backward_reference(x.data(), w.data(), dy.data(), dx.data(), dw.data(), db.data(), g);
  };
  Tensor dx, dw, db, dx2, dw2, db2;
  backward(dx, dw, db);
  backward(dx2, dw2, db2);
  CHECK(dx.to_vector() == dx2.to_vector());
  CHECK(dw.to_vector() == dw2.to_vector());

  const Tensor other_x = random_tensor(x.shape(), rng);
  const Tensor other_w = random_tensor(w.shape(), rng);
  Tensor y_x = Tensor::empty(y.shape()), y_w = Tensor::empty(y.shape());
  conv2d_forward_reference(other_x.data(), w.data(), nullptr, y_x.data(), g);
  conv2d_forward_reference(x.data(), other_w.data(), nullptr, y_w.data(), g);
  CHECK(dot(other_x, dx) == Approx(dot(y_x, dy)).epsilon(1e-5));
  CHECK(dot(other_w, dw) == Approx(dot(y_w, dy)).epsilon(1e-5));
  for (int o = 0; o < g.O; ++o) {
    double total = 0.0;
    for (int n = 0; n < g.N; ++n)
      for (int p = 0; p < g.OH * g.OW; ++p) total += dy.data()[(n * g.O + o) * g.OH * g.OW + p];
    CHECK(db.data()[o] == Approx(total).epsilon(1e-5));
  }

  // The transposed kernels: forward is conv2d's input-gradient (checked above against the
  // identity), so with the same weight read as IOHW, conv_transpose2d(dy) must equal dx.
  ConvGeometry t{g.N, g.O, g.OH, g.OW, g.C, g.K, g.stride, g.padding, g.dilation, 0, g.H, g.W};
  Tensor transposed = Tensor::empty(x.shape());
  conv_transpose2d_forward_reference(dy.data(), w.data(), nullptr, transposed.data(), t);
  worst = 0.0;
  for (int64_t i = 0; i < dx.numel(); ++i)
    worst = std::max(worst, double{std::abs(transposed.data()[i] - dx.data()[i])});
  CHECK(worst < 1e-5);
  // And its backward's input-gradient is conv2d's forward.
  Tensor t_dx = Tensor::zeros(dy.shape());
  conv_transpose2d_backward_reference(dy.data(), w.data(), x.data(), t_dx.data(), nullptr, nullptr,
                                      t);
  Tensor y_plain = Tensor::empty(y.shape());
  conv2d_forward_reference(x.data(), w.data(), nullptr, y_plain.data(), g);
  worst = 0.0;
  for (int64_t i = 0; i < y_plain.numel(); ++i)
    worst = std::max(worst, double{std::abs(t_dx.data()[i] - y_plain.data()[i])});
  CHECK(worst < 1e-5);
  set_num_threads(previous_threads);
}
