// bf16 mixed precision (nn/precision.h): the bf16 conv kernels (nn/conv_direct.h) against the
// fp32 reference kernels, the rounding they use, the scoped setting and the refusal.
//
// The bounds. bf16 keeps 8 significant bits, so rounding a value x gives x(1 + e), |e| <= u with
// u = 2^-8 (round to nearest). A product of two rounded operands is exact in fp32 (8 + 8 bits),
// so a bf16 sum of n products differs from the fp32 sum of the same rounded operands only by the
// order of fp32 additions: |error| <= gamma(n) * sum |a_k b_k|, gamma(n) = n u32 / (1 - n u32),
// u32 = 2^-24 (Higham, 3.1). Against the unrounded fp32 operands it adds the rounding of both:
// |error| <= ((1 + u)^2 - 1 + gamma(n)) * sum |a_k b_k|. Each bound is checked per output with
// sum |a_k b_k| computed by the reference kernel on the absolute values; n counts the products
// plus the initial value (bias, or the gradient buffer the backward adds into).
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "nn/autograd.h"
#include "nn/conv_direct.h"
#include "nn/conv_kernels.h"
#include "nn/ops.h"
#include "nn/precision.h"
#include "nn/rng.h"
#include "nn/threads.h"
#include "tests/test_helpers.h"

using namespace roadfuse::nn;
using roadfuse::test::max_abs_diff;
using roadfuse::test::random_vector;

namespace {

std::vector<float> rounded(const std::vector<float>& v) {
  std::vector<float> out(v.size());
  round_to_bf16(v.data(), out.data(), static_cast<int64_t>(v.size()));
  return out;
}

std::vector<float> absolute(const std::vector<float>& v) {
  std::vector<float> out(v.size());
  for (std::size_t i = 0; i < v.size(); ++i) out[i] = std::fabs(v[i]);
  return out;
}

ConvGeometry geometry(int N, int C, int H, int W, int O, int K, int p, int d) {
  ConvGeometry g{N, C, H, W, O, K, 1, p, d, 0, 0, 0};
  const Conv2dOptions o{.stride = 1, .padding = p, .dilation = d};
  g.OH = static_cast<int>(conv_output_size(H, K, o));
  g.OW = static_cast<int>(conv_output_size(W, K, o));
  return g;
}

std::string describe(const ConvGeometry& g) {
  std::ostringstream out;
  out << "N" << g.N << " C" << g.C << " " << g.H << "x" << g.W << " O" << g.O << " K" << g.K
      << " p" << g.padding << " d" << g.dilation;
  return out.str();
}

double gamma(int64_t n) {
  const double u32 = std::ldexp(1.0, -24);
  return static_cast<double>(n) * u32 / (1.0 - static_cast<double>(n) * u32);
}

constexpr double kBf16Unit = 1.0 / 256.0;  // u = 2^-8

// How far `got` is from `want`, per element, in units of its bound scale[i] * factor; the largest.
double worst_ratio(const std::vector<float>& got, const std::vector<float>& want,
                   const std::vector<float>& scale, double factor) {
  double worst = 0.0;
  for (std::size_t i = 0; i < got.size(); ++i) {
    const double bound = factor * static_cast<double>(scale[i]) + 1e-30;
    worst = std::max(worst, std::fabs(static_cast<double>(got[i]) - want[i]) / bound);
  }
  return worst;
}

struct Operands {
  std::vector<float> x, w, b, dy, dx0, dw0, db0;
};

Operands random_operands(const ConvGeometry& g, uint64_t seed) {
  Rng rng(seed);
  Operands o;
  o.x = random_vector(static_cast<std::size_t>(g.N) * g.C * g.H * g.W, rng);
  o.w = random_vector(static_cast<std::size_t>(g.O) * g.C * g.K * g.K, rng);
  o.b = random_vector(static_cast<std::size_t>(g.O), rng);
  o.dy = random_vector(static_cast<std::size_t>(g.N) * g.O * g.OH * g.OW, rng);
  o.dx0 = random_vector(o.x.size(), rng);  // the backward adds into these
  o.dw0 = random_vector(o.w.size(), rng);
  o.db0 = random_vector(o.b.size(), rng);
  return o;
}

// The reduction rows below which the weight gradient stays fp32 (nn/conv_direct.h).
bool weight_grad_in_bf16(const ConvGeometry& g) { return int64_t{g.C} * g.K * g.K >= 64; }

// Geometries: odd channel counts (a zero pad channel in the last pair), O off the 8- and
// 16-channel panels, batch > 1, padding 0-2, dilation 2, 1x1, an odd number of slab pixels per
// task whose last one is a real output pixel (5 x 7 at 1x1: the weight gradient's last pixel
// pair), a first layer's 3 channels (fp32 weight gradient), and weights larger than the kernels'
// L2 block (131 -> 200 channels: two uneven passes over each output tile, both ways).
const std::vector<ConvGeometry>& geometries() {
  static const std::vector<ConvGeometry> all = {
      geometry(2, 9, 13, 11, 20, 3, 1, 1),   geometry(1, 33, 17, 19, 40, 3, 1, 1),
      geometry(1, 8, 10, 10, 16, 3, 2, 2),   geometry(3, 70, 5, 6, 9, 1, 0, 1),
      geometry(1, 16, 6, 7, 8, 3, 0, 1),     geometry(2, 3, 12, 9, 7, 3, 1, 1),
      geometry(1, 64, 9, 7, 33, 3, 1, 1),    geometry(1, 64, 5, 7, 16, 1, 0, 1),
      geometry(1, 131, 5, 9, 200, 3, 1, 1),
  };
  return all;
}

}  // namespace

TEST_CASE("nn: bf16 rounding is round to nearest even, as the kernels round", "[nn][bf16]") {
  if (!bf16_supported()) {
    WARN("skipped: " << bf16_unsupported_reason());
    return;
  }
  const float one = 1.0f;
  const std::vector<float> in = {
      1.0f,
      std::ldexp(one, 0) + std::ldexp(one, -8),       // halfway between 1 and 1 + 2^-7: to even 1
      1.0f + 3.0f * std::ldexp(one, -8),              // halfway, odd below: up to 1 + 2^-6
      1.0f + std::ldexp(one, -8) + std::ldexp(one, -20),  // just above halfway: up
      -2.5f,
      3.1415926f,
      std::numeric_limits<float>::max(),              // rounds up out of range: +inf
      std::numeric_limits<float>::infinity(),
      1e-40f,                                         // a denormal: flushed to +0
  };
  std::vector<float> out(in.size());
  round_to_bf16(in.data(), out.data(), static_cast<int64_t>(in.size()));
  CHECK(out[0] == 1.0f);
  CHECK(out[1] == 1.0f);
  CHECK(out[2] == 1.0f + std::ldexp(one, -6));
  CHECK(out[3] == 1.0f + std::ldexp(one, -7));
  CHECK(out[4] == -2.5f);
  CHECK(out[5] == 3.140625f);  // 3.1415926 = 1.1001001 0000111... x 2^1: 8 bits give 3.140625
  CHECK(std::isinf(out[6]));
  CHECK(std::isinf(out[7]));
  CHECK(out[8] == 0.0f);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  float nan_out = 0.0f;
  round_to_bf16(&nan, &nan_out, 1);
  CHECK(std::isnan(nan_out));
  // Every rounded value is within u of its input (relative), and rounding is idempotent.
  Rng rng(5);
  const std::vector<float> r = random_vector(1000, rng);
  const std::vector<float> once = rounded(r), twice = rounded(once);
  for (std::size_t i = 0; i < r.size(); ++i) {
    REQUIRE(std::fabs(once[i] - r[i]) <= kBf16Unit * std::fabs(r[i]));
    uint32_t bits;
    std::memcpy(&bits, &once[i], sizeof bits);
    REQUIRE((bits & 0xffffu) == 0u);
    REQUIRE(twice[i] == once[i]);
  }
}

TEST_CASE("nn: bf16 conv kernels match fp32 on the rounded operands, within the bounds",
          "[nn][bf16][conv]") {
  if (!bf16_supported()) {
    WARN("skipped: " << bf16_unsupported_reason());
    return;
  }
  uint64_t seed = 100;
  for (const ConvGeometry& g : geometries()) {
    INFO(describe(g));
    REQUIRE(conv2d_direct_supported(g));
    const Operands o = random_operands(g, ++seed);
    const std::vector<float> xr = rounded(o.x), wr = rounded(o.w), dyr = rounded(o.dy);
    const std::vector<float> xa = absolute(xr), wa = absolute(wr), dya = absolute(dyr);
    const int64_t reduction = int64_t{g.C} * g.K * g.K;
    const int64_t pixels = int64_t{g.N} * g.OH * g.OW;

    // Forward, with bias: y = sum_k x w + b.
    std::vector<float> y(o.dy.size()), y_ref(y.size()), y_fp32(y.size()), scale(y.size());
    conv2d_forward_bf16(o.x.data(), o.w.data(), o.b.data(), y.data(), g);
    conv2d_forward_reference(xr.data(), wr.data(), o.b.data(), y_ref.data(), g);
    conv2d_forward_reference(o.x.data(), o.w.data(), o.b.data(), y_fp32.data(), g);
    const std::vector<float> ba = absolute(o.b);
    conv2d_forward_reference(xa.data(), wa.data(), ba.data(), scale.data(), g);
    CHECK(worst_ratio(y, y_ref, scale, 2.0 * gamma(reduction + 1)) <= 1.0);
    const double against_fp32 = (1 + kBf16Unit) * (1 + kBf16Unit) - 1 + gamma(reduction + 1);
    CHECK(worst_ratio(y, y_fp32, scale, against_fp32) <= 1.0);
    // The operands really were rounded: the fp32 result is further away than fp32 rounding.
    CHECK(max_abs_diff(y, y_fp32) > 10.0 * max_abs_diff(y, y_ref));

    // Fused ReLU: the same sums, clamped.
    std::vector<float> y_relu(y.size());
    conv2d_relu_forward_bf16(o.x.data(), o.w.data(), o.b.data(), y_relu.data(), g);
    for (std::size_t i = 0; i < y.size(); ++i) REQUIRE(y_relu[i] == std::max(0.0f, y[i]));

    // Backward: dx (bf16, from the rounded dy and w), dw (bf16 from the rounded x and dy when
    // C*K*K >= 64, else fp32), db (fp32 sums of dy). Each adds into its buffer.
    std::vector<float> dx = o.dx0, dw = o.dw0, db = o.db0;
    conv2d_backward_bf16(o.x.data(), o.w.data(), o.dy.data(), dx.data(), dw.data(), db.data(), g);
    std::vector<float> dx_ref = o.dx0, dw_ref = o.dw0, db_ref = o.db0;
    const bool dw_bf16 = weight_grad_in_bf16(g);
    const std::vector<float>& x_for_dw = dw_bf16 ? xr : o.x;
    conv2d_backward_reference(xr.data(), wr.data(), dyr.data(), dx_ref.data(), nullptr, nullptr, g);
    conv2d_backward_reference(x_for_dw.data(), o.w.data(), dw_bf16 ? dyr.data() : o.dy.data(),
                              nullptr, dw_ref.data(), nullptr, g);
    conv2d_backward_reference(o.x.data(), o.w.data(), o.dy.data(), nullptr, nullptr, db_ref.data(),
                              g);
    std::vector<float> dx_scale = absolute(o.dx0), dw_scale = absolute(o.dw0);
    const std::vector<float> xall = absolute(x_for_dw), dyall = absolute(dw_bf16 ? dyr : o.dy);
    conv2d_backward_reference(xa.data(), wa.data(), dya.data(), dx_scale.data(), nullptr, nullptr, g);
    conv2d_backward_reference(xall.data(), wa.data(), dyall.data(), nullptr, dw_scale.data(),
                              nullptr, g);
    CHECK(worst_ratio(dx, dx_ref, dx_scale, 2.0 * gamma(int64_t{g.O} * g.K * g.K + 1)) <= 1.0);
    CHECK(worst_ratio(dw, dw_ref, dw_scale, 2.0 * gamma(pixels + 1)) <= 1.0);
    for (std::size_t i = 0; i < db.size(); ++i)
      REQUIRE(db[i] == Approx(db_ref[i]).margin(1e-4).epsilon(1e-5));
    (void)reduction;
  }
}

TEST_CASE("nn: bf16 conv kernels give the same bits on 1 and 2 threads", "[nn][bf16][conv]") {
  if (!bf16_supported()) {
    WARN("skipped: " << bf16_unsupported_reason());
    return;
  }
  const int saved = num_threads();
  uint64_t seed = 300;
  for (const ConvGeometry& g : geometries()) {
    INFO(describe(g));
    const Operands o = random_operands(g, ++seed);
    std::vector<float> y[2], dx[2], dw[2];
    for (int t = 0; t < 2; ++t) {
      set_num_threads(t + 1);
      y[t].resize(o.dy.size());
      dx[t] = o.dx0;
      dw[t] = o.dw0;
      conv2d_forward_bf16(o.x.data(), o.w.data(), o.b.data(), y[t].data(), g);
      conv2d_backward_bf16(o.x.data(), o.w.data(), o.dy.data(), dx[t].data(), dw[t].data(),
                           nullptr, g);
    }
    CHECK(y[0] == y[1]);
    CHECK(dx[0] == dx[1]);
    CHECK(dw[0] == dw[1]);
  }
  set_num_threads(saved);
}

TEST_CASE("nn: conv2d under a bf16 guard runs bf16, and its backward too after the guard",
          "[nn][bf16][conv]") {
  if (!bf16_supported()) {
    WARN("skipped: " << bf16_unsupported_reason());
    return;
  }
  const ConvGeometry g = geometry(2, 9, 13, 11, 20, 3, 1, 1);
  const Operands o = random_operands(g, 7);
  auto tensor = [](const std::vector<float>& v, const Shape& shape) {
    Tensor t = Tensor::zeros(shape);
    std::copy(v.begin(), v.end(), t.data());
    return t;
  };
  auto run = [&](bool bf16, std::vector<float>& y, std::vector<float>& dw) {
    Tensor x = tensor(o.x, {g.N, g.C, g.H, g.W});
    Tensor w = tensor(o.w, {g.O, g.C, g.K, g.K});
    Tensor b = tensor(o.b, {g.O});
    w.set_requires_grad(true);
    Tensor out;
    {
      std::optional<PrecisionGuard> guard;
      if (bf16) guard.emplace(Precision::bf16);
      CHECK(conv_precision() == (bf16 ? Precision::bf16 : Precision::fp32));
      out = conv2d(x, w, b, Conv2dOptions{.stride = 1, .padding = g.padding, .dilation = 1});
    }
    CHECK(conv_precision() == Precision::fp32);  // the guard restored it
    Tensor dyt = tensor(o.dy, {g.N, g.O, g.OH, g.OW});
    sum(mul(out, dyt)).backward();
    y.assign(out.data(), out.data() + out.numel());
    dw.assign(w.grad(), w.grad() + w.numel());
  };
  std::vector<float> y16, dw16, y32, dw32;
  run(true, y16, dw16);
  run(false, y32, dw32);
  // The op's results are the bf16 kernels' bits, the backward's too although it ran after the
  // guard ended.
  std::vector<float> y_kernel(y16.size()), dw_kernel(dw16.size(), 0.0f);
  conv2d_forward_bf16(o.x.data(), o.w.data(), o.b.data(), y_kernel.data(), g);
  conv2d_backward_bf16(o.x.data(), o.w.data(), o.dy.data(), nullptr, dw_kernel.data(), nullptr, g);
  CHECK(y16 == y_kernel);
  CHECK(dw16 == dw_kernel);
  CHECK(y16 != y32);
  CHECK(dw16 != dw32);
}

TEST_CASE("nn: bf16 is refused where it is not supported, naming why", "[nn][bf16]") {
  const char* saved = std::getenv("ROADFUSE_DISABLE_BF16");
  const std::string keep = saved ? saved : "";
  setenv("ROADFUSE_DISABLE_BF16", "1", 1);
  CHECK_FALSE(bf16_supported());
  CHECK_THAT(bf16_unsupported_reason(), Catch::Contains("ROADFUSE_DISABLE_BF16"));
  CHECK_THROWS_WITH(PrecisionGuard(Precision::bf16), Catch::Contains("bf16"));
  CHECK(conv_precision() == Precision::fp32);
  { const PrecisionGuard fp32(Precision::fp32); }  // fp32 is always there
  if (saved) setenv("ROADFUSE_DISABLE_BF16", keep.c_str(), 1);
  else unsetenv("ROADFUSE_DISABLE_BF16");
  CHECK(precision_from_name("bf16") == Precision::bf16);
  CHECK(std::string(precision_name(Precision::fp32)) == "fp32");
  CHECK_THROWS_WITH(precision_from_name("fp16"), Catch::Contains("\"fp16\""));
}
