// The Winograd kernels (nn/conv_winograd.h) against the reference kernels, each output within
// the error bound stated in nn/conv_winograd.h (derived there; docs: bench/README.md), on the
// stride-1 3x3 shapes: odd sizes whose tiles hang over the edge, padding 0..2, batch > 1,
// tiny and U-Net-like layers, chunks of several tile rows. Both tiles, forward (with bias and
// ReLU) and both gradients, which must *add*.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <sstream>
#include <string>
#include <vector>

#include "nn/conv_fast.h"
#include "nn/conv_kernels.h"
#include "nn/conv_winograd.h"
#include "nn/ops.h"
#include "nn/rng.h"
#include "nn/tensor.h"
#include "nn/threads.h"
#include "tests/test_helpers.h"

using namespace roadfuse::nn;
using roadfuse::test::random_vector;

namespace {

constexpr double kEps = 1.0 / (1 << 24);  // fp32 unit roundoff

ConvGeometry geometry(int N, int C, int H, int W, int O, int p) {
  ConvGeometry g{N, C, H, W, O, 3, 1, p, 1, 0, 0, 0};
  g.OH = H + 2 * p - 2;
  g.OW = W + 2 * p - 2;
  return g;
}

std::string describe(const ConvGeometry& g) {
  std::ostringstream out;
  out << "N" << g.N << " C" << g.C << " " << g.H << "x" << g.W << " O" << g.O << " p" << g.padding;
  return out.str();
}

int tile_size(WinogradTile tile) { return tile == WinogradTile::f4x4 ? 4 : 2; }

// Per output y[n][o][oh][ow]: S = sum_c (max |x[n][c]| over the output's input tile) *
// sum |w[o][c]|, the tile being the (m+2)^2 input pixels (zero outside) its m x m tile reads.
std::vector<double> forward_scale(const float* x, const float* w, const ConvGeometry& g, int m) {
  const int th = (g.OH + m - 1) / m, tw = (g.OW + m - 1) / m;
  std::vector<double> tile_max(static_cast<std::size_t>(g.N) * g.C * th * tw, 0.0);
  for (int n = 0; n < g.N; ++n)
    for (int c = 0; c < g.C; ++c)
      for (int ty = 0; ty < th; ++ty)
        for (int tx = 0; tx < tw; ++tx) {
          double mx = 0.0;
          for (int r = 0; r < m + 2; ++r)
            for (int s = 0; s < m + 2; ++s) {
              const int ih = ty * m - g.padding + r, iw = tx * m - g.padding + s;
              if (ih < 0 || ih >= g.H || iw < 0 || iw >= g.W) continue;
              mx = std::max(mx, std::fabs(double{x[((int64_t{n} * g.C + c) * g.H + ih) * g.W + iw]}));
            }
          tile_max[((int64_t{n} * g.C + c) * th + ty) * tw + tx] = mx;
        }
  std::vector<double> wsum(static_cast<std::size_t>(g.O) * g.C, 0.0);
  for (int64_t i = 0; i < int64_t{g.O} * g.C; ++i)
    for (int k = 0; k < 9; ++k) wsum[static_cast<std::size_t>(i)] += std::fabs(double{w[i * 9 + k]});
  std::vector<double> S(static_cast<std::size_t>(g.N) * g.O * g.OH * g.OW, 0.0);
  for (int n = 0; n < g.N; ++n)
    for (int o = 0; o < g.O; ++o)
      for (int oh = 0; oh < g.OH; ++oh)
        for (int ow = 0; ow < g.OW; ++ow) {
          double s = 0.0;
          for (int c = 0; c < g.C; ++c)
            s += tile_max[((int64_t{n} * g.C + c) * th + oh / m) * tw + ow / m] *
                 wsum[static_cast<std::size_t>(int64_t{o} * g.C + c)];
          S[((static_cast<std::size_t>(n) * g.O + o) * g.OH + oh) * g.OW + ow] = s;
        }
  return S;
}

// The bound of nn/conv_winograd.h on each output, plus the reference's own error (a sum of 9C
// products, each term at most max|x| |w|).
std::vector<double> forward_bound(const float* x, const float* w, const ConvGeometry& g,
                                  WinogradTile tile) {
  const int m = tile_size(tile);
  const double beta = winograd_amplification(tile);
  std::vector<double> bound = forward_scale(x, w, g, m);
  for (double& b : bound) b *= ((g.C + 4.0 * (m + 2)) * beta + 9.0 * g.C) * kEps;
  return bound;
}

// Per weight entry dw[o][c][.]: sum over images and output tiles of (sum |dy| over the tile) *
// (max |x| over its input tile), times the weight gradient's bound (chain over all tiles) plus the
// reference's (a sum over every output pixel).
std::vector<double> weight_grad_bound(const float* x, const float* dy, const ConvGeometry& g,
                                      WinogradTile tile) {
  const int m = tile_size(tile);
  const int th = (g.OH + m - 1) / m, tw = (g.OW + m - 1) / m;
  const double beta = winograd_weight_amplification(tile);
  const double tiles = static_cast<double>(g.N) * th * tw;
  const double factor = ((tiles + 4.0 * (m + 2)) * beta + static_cast<double>(g.N) * g.OH * g.OW) * kEps;
  std::vector<double> bound(static_cast<std::size_t>(g.O) * g.C * 9, 0.0);
  for (int n = 0; n < g.N; ++n)
    for (int ty = 0; ty < th; ++ty)
      for (int tx = 0; tx < tw; ++tx) {
        std::vector<double> xmax(static_cast<std::size_t>(g.C), 0.0), dysum(static_cast<std::size_t>(g.O), 0.0);
        for (int c = 0; c < g.C; ++c)
          for (int r = 0; r < m + 2; ++r)
            for (int s = 0; s < m + 2; ++s) {
              const int ih = ty * m - g.padding + r, iw = tx * m - g.padding + s;
              if (ih < 0 || ih >= g.H || iw < 0 || iw >= g.W) continue;
              xmax[static_cast<std::size_t>(c)] = std::max(
                  xmax[static_cast<std::size_t>(c)],
                  std::fabs(double{x[((int64_t{n} * g.C + c) * g.H + ih) * g.W + iw]}));
            }
        for (int o = 0; o < g.O; ++o)
          for (int i = 0; i < m; ++i)
            for (int j = 0; j < m; ++j) {
              const int oh = ty * m + i, ow = tx * m + j;
              if (oh >= g.OH || ow >= g.OW) continue;
              dysum[static_cast<std::size_t>(o)] +=
                  std::fabs(double{dy[((int64_t{n} * g.O + o) * g.OH + oh) * g.OW + ow]});
            }
        for (int o = 0; o < g.O; ++o)
          for (int c = 0; c < g.C; ++c)
            for (int k = 0; k < 9; ++k)
              bound[(static_cast<std::size_t>(o) * g.C + c) * 9 + k] +=
                  dysum[static_cast<std::size_t>(o)] * xmax[static_cast<std::size_t>(c)];
      }
  for (double& b : bound) b *= factor;
  return bound;
}

// The largest |got - want| / bound (<= 1 passes), and the error relative to the bound's scale.
double worst_ratio(const std::vector<float>& got, const std::vector<float>& want,
                   const std::vector<double>& bound) {
  REQUIRE(got.size() == want.size());
  REQUIRE(got.size() == bound.size());
  double worst = 0.0;
  for (std::size_t i = 0; i < got.size(); ++i) {
    const double err = std::fabs(double{got[i]} - double{want[i]});
    worst = std::max(worst, err / std::max(bound[i], 1e-30));
  }
  return worst;
}

struct WinogradData {
  std::vector<float> x, w, b, dy, dx, dw, db;
};

WinogradData winograd_data(const ConvGeometry& g, uint64_t seed) {
  Rng rng(seed);
  WinogradData d;
  d.x = random_vector(static_cast<std::size_t>(g.N) * g.C * g.H * g.W, rng);
  d.w = random_vector(static_cast<std::size_t>(g.O) * g.C * 9, rng);
  d.b = random_vector(static_cast<std::size_t>(g.O), rng);
  d.dy = random_vector(static_cast<std::size_t>(g.N) * g.O * g.OH * g.OW, rng);
  d.dx = random_vector(d.x.size(), rng);
  d.dw = random_vector(d.w.size(), rng);
  d.db = random_vector(d.b.size(), rng);
  return d;
}

// Subtracts the starting contents, so the bound applies to what the backward added.
std::vector<float> added(const std::vector<float>& after, const std::vector<float>& before) {
  std::vector<float> out(after.size());
  for (std::size_t i = 0; i < after.size(); ++i) out[i] = after[i] - before[i];
  return out;
}

void check_winograd(const ConvGeometry& g, WinogradTile tile, uint64_t seed) {
  INFO(describe(g) << (tile == WinogradTile::f4x4 ? " F(4x4,3x3)" : " F(2x2,3x3)"));
  REQUIRE(conv2d_winograd_supported(g));
  const WinogradData in = winograd_data(g, seed);
  const std::size_t y_size = in.dy.size();

  // Forward without bias: bounded per output.
  std::vector<float> y(y_size, 7.0f), ref(y_size, -7.0f);
  conv2d_forward_winograd(in.x.data(), in.w.data(), nullptr, y.data(), g, tile);
  conv2d_forward_reference(in.x.data(), in.w.data(), nullptr, ref.data(), g);
  const double forward_ratio = worst_ratio(y, ref, forward_bound(in.x.data(), in.w.data(), g, tile));
  CHECK(forward_ratio <= 1.0);
  // With bias, and with bias + ReLU: the bias adds one rounding of at most |b|.
  std::vector<float> yb(y_size), yr(y_size), refb(y_size);
  conv2d_forward_winograd(in.x.data(), in.w.data(), in.b.data(), yb.data(), g, tile);
  conv2d_relu_forward_winograd(in.x.data(), in.w.data(), in.b.data(), yr.data(), g, tile);
  conv2d_forward_reference(in.x.data(), in.w.data(), in.b.data(), refb.data(), g);
  std::vector<double> bias_bound = forward_bound(in.x.data(), in.w.data(), g, tile);
  const int64_t pixels = int64_t{g.OH} * g.OW;
  for (std::size_t i = 0; i < y_size; ++i)
    bias_bound[i] += 4 * kEps * (std::fabs(refb[i]) + std::fabs(in.b[(i / pixels) % g.O]));
  CHECK(worst_ratio(yb, refb, bias_bound) <= 1.0);
  std::vector<float> relu_ref(refb);
  for (float& v : relu_ref) v = std::max(v, 0.0f);
  CHECK(worst_ratio(yr, relu_ref, bias_bound) <= 1.0);

  // Backward: dx through the flipped, transposed kernel (its own forward bound), dw with the
  // weight gradient's bound, db exact up to the sum's rounding.
  WinogradData fast = in, refd = in;
  conv2d_backward_winograd(in.x.data(), in.w.data(), in.dy.data(), fast.dx.data(), fast.dw.data(),
                           fast.db.data(), g, tile, tile);
  conv2d_backward_reference(in.x.data(), in.w.data(), in.dy.data(), refd.dx.data(), refd.dw.data(),
                            refd.db.data(), g);
  Buffer flipped;
  const ConvGeometry t = input_grad_as_conv(in.w.data(), flipped, g);
  const std::vector<double> dx_bound = forward_bound(in.dy.data(), flipped.data(), t, tile);
  const double dx_ratio = worst_ratio(added(fast.dx, in.dx), added(refd.dx, in.dx), dx_bound);
  CHECK(dx_ratio <= 1.0);
  const std::vector<double> dw_bound = weight_grad_bound(in.x.data(), in.dy.data(), g, tile);
  const double dw_ratio = worst_ratio(added(fast.dw, in.dw), added(refd.dw, in.dw), dw_bound);
  CHECK(dw_ratio <= 1.0);
  CHECK(roadfuse::test::relative_error(fast.db, refd.db) < 1e-5);
  // The additions happened (not an assignment that happens to match).
  CHECK(roadfuse::test::relative_error(fast.dx, added(fast.dx, in.dx)) > 1e-3);
  CHECK(roadfuse::test::relative_error(fast.dw, added(fast.dw, in.dw)) > 1e-3);
  // Each gradient alone gives the same bits as all together.
  WinogradData dx_only = in, dw_only = in;
  conv2d_backward_winograd(in.x.data(), in.w.data(), in.dy.data(), dx_only.dx.data(), nullptr,
                           nullptr, g, tile, tile);
  conv2d_backward_winograd(in.x.data(), in.w.data(), in.dy.data(), nullptr, dw_only.dw.data(),
                           nullptr, g, tile, tile);
  CHECK(dx_only.dx == fast.dx);
  CHECK(dw_only.dw == fast.dw);
  // Measured on these shapes: at most 1 % of the bound (F(4x4): errors up to about 30 eps S,
  // F(2x2) about 4 eps S), and within the 1e-4 the other fast kernels are held to.
  CHECK(roadfuse::test::relative_error(y, ref) < 1e-4);
  CHECK(roadfuse::test::relative_error(added(fast.dx, in.dx), added(refd.dx, in.dx)) < 1e-4);
  CHECK(roadfuse::test::relative_error(added(fast.dw, in.dw), added(refd.dw, in.dw)) < 1e-4);
}

}  // namespace

TEST_CASE("nn: Winograd conv2d matches the reference within its error bound",
          "[nn][conv][winograd]") {
  const std::vector<ConvGeometry> cases = {
      //       N  C   H    W   O  p
      geometry(1, 3, 7, 9, 5, 1),       // odd sizes: the last tiles hang over the edge
      geometry(2, 4, 13, 11, 8, 1),     // 4-channel input, batch 2
      geometry(1, 3, 4, 4, 2, 0),       // no padding: a 2x2 output, one F(4x4) tile
      geometry(1, 2, 6, 7, 3, 2),       // padding 2 (its input gradient has padding 0)
      geometry(1, 1, 1, 1, 3, 1),       // single pixel
      geometry(2, 5, 9, 1, 9, 1),       // one column
      geometry(1, 40, 9, 30, 24, 1),    // 360 reduction steps
      geometry(4, 4, 32, 104, 16, 1),   // U-Net first layer, batch 4
      geometry(1, 64, 16, 52, 128, 1),  // deep, wide, non-square
      geometry(1, 32, 80, 200, 8, 1),   // many tile rows: several chunks
      geometry(2, 131, 5, 9, 70, 1),    // odd channel counts
  };
  uint64_t seed = 900;
  for (const int threads : {1, 2})
    for (const WinogradTile tile : {WinogradTile::f4x4, WinogradTile::f2x2})
      for (const ConvGeometry& g : cases) {
        set_num_threads(threads);
        INFO("threads " << threads);
        check_winograd(g, tile, seed++);
      }
  set_num_threads(0);
  CHECK_FALSE(conv2d_winograd_supported(ConvGeometry{1, 3, 9, 9, 4, 3, 2, 1, 1, 0, 5, 5}));
  CHECK_FALSE(conv2d_winograd_supported(ConvGeometry{1, 3, 9, 9, 4, 5, 1, 2, 1, 0, 9, 9}));
  CHECK_FALSE(conv2d_winograd_supported(ConvGeometry{1, 3, 9, 9, 4, 3, 1, 2, 2, 0, 9, 9}));
  CHECK_FALSE(conv2d_winograd_supported(ConvGeometry{1, 3, 9, 9, 4, 3, 1, 3, 1, 0, 13, 13}));
}

// The bound's constants, as nn/conv_winograd.h and bench/README.md state them.
TEST_CASE("nn: Winograd amplification constants", "[nn][conv][winograd]") {
  CHECK(winograd_amplification(WinogradTile::f2x2) == Approx(16.0));
  CHECK(winograd_amplification(WinogradTile::f4x4) == Approx(7744.0 / 9.0));  // 860.4
  CHECK(winograd_weight_amplification(WinogradTile::f2x2) == Approx(16.0));
  CHECK(winograd_weight_amplification(WinogradTile::f4x4) == Approx(7744.0 / 9.0));
}

// Chunks and GEMMs are split the same way whatever the thread count, and every sum has one
// order: forward and both gradients are bit-identical on 1 and 2 threads.
TEST_CASE("nn: Winograd conv2d gives the same bits on 1 and 2 threads", "[nn][conv][winograd]") {
  const ConvGeometry g = geometry(4, 16, 20, 60, 24, 1);
  const WinogradData in = winograd_data(g, 4343);
  std::vector<WinogradData> runs;
  for (const int threads : {1, 2}) {
    set_num_threads(threads);
    WinogradData out = in;
    conv2d_forward_winograd(in.x.data(), in.w.data(), in.b.data(), out.dy.data(), g);
    conv2d_backward_winograd(in.x.data(), in.w.data(), in.dy.data(), out.dx.data(), out.dw.data(),
                             out.db.data(), g);
    runs.push_back(out);
  }
  set_num_threads(0);
  CHECK(runs[0].dy == runs[1].dy);  // the forward's output
  CHECK(runs[0].dx == runs[1].dx);
  CHECK(runs[0].dw == runs[1].dw);
  CHECK(runs[0].db == runs[1].db);
}
