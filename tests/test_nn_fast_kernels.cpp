// The fast conv kernels (nn/conv_fast.h) against the reference kernels, on a table of shapes:
// odd sizes, stride 2 and 3, padding (including more than the kernel reaches), dilation, 1x1,
// 5x5, non-square, batch > 1, 2-5 input channels, and tiles that split an image.
// Backward kernels must *add*: every gradient buffer starts with the same random contents.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include "nn/allocator.h"
#include "nn/allocator_stats.h"
#include "nn/autograd.h"
#include "nn/conv_fast.h"
#include "nn/conv_kernels.h"
#include "nn/conv_direct.h"
#include "nn/ops.h"
#include "nn/rng.h"
#include "nn/threads.h"
#include "tests/test_helpers.h"

using namespace roadfuse::nn;
using roadfuse::test::random_tensor;
using roadfuse::test::random_vector;
using roadfuse::test::relative_error;

#if defined(__AVX512F__)
#define CONV2D_DIRECT_EXPECTED true
#else
#define CONV2D_DIRECT_EXPECTED false  // the direct entry points fall back to the tiled kernels
#endif

namespace {

std::string describe(const ConvGeometry& g) {
  std::ostringstream out;  // (string + string chains trip a GCC 12 -Wrestrict false positive)
  out << "N" << g.N << " C" << g.C << " " << g.H << "x" << g.W << " O" << g.O << " K" << g.K
      << " s" << g.stride << " p" << g.padding << " d" << g.dilation;
  return out.str();
}

ConvGeometry conv_geometry(int N, int C, int H, int W, int O, int K, int s, int p, int d) {
  ConvGeometry g{N, C, H, W, O, K, s, p, d, 0, 0, 0};
  const Conv2dOptions o{.stride = s, .padding = p, .dilation = d};
  g.OH = static_cast<int>(conv_output_size(H, K, o));
  g.OW = static_cast<int>(conv_output_size(W, K, o));
  return g;
}

ConvGeometry transpose_geometry(int N, int C, int H, int W, int O, int K, int s, int p, int d,
                                int op) {
  ConvGeometry g{N, C, H, W, O, K, s, p, d, op, 0, 0};
  const ConvTranspose2dOptions o{.stride = s, .padding = p, .output_padding = op, .dilation = d};
  g.OH = static_cast<int>(conv_transpose_output_size(H, K, o));
  g.OW = static_cast<int>(conv_transpose_output_size(W, K, o));
  return g;
}

struct Buffers {
  std::vector<float> x, w, b, dy, dx, dw, db;
};

Buffers random_buffers(const ConvGeometry& g, std::size_t x_size, std::size_t w_size,
                       std::size_t y_size, uint64_t seed) {
  Rng rng(seed);
  Buffers buf;
  buf.x = random_vector(x_size, rng);
  buf.w = random_vector(w_size, rng);
  buf.b = random_vector(static_cast<std::size_t>(g.O), rng);
  buf.dy = random_vector(y_size, rng);
  buf.dx = random_vector(x_size, rng);  // backward adds onto whatever is there
  buf.dw = random_vector(w_size, rng);
  buf.db = random_vector(static_cast<std::size_t>(g.O), rng);
  return buf;
}

using Forward = void (*)(const float*, const float*, const float*, float*, const ConvGeometry&);
using Backward = void (*)(const float*, const float*, const float*, float*, float*, float*,
                          const ConvGeometry&);

// Runs fast and reference on the same inputs; forward with and without bias, backward with all
// gradients and with dx only / dw only.
void check_against_reference(const ConvGeometry& g, std::size_t x_size, std::size_t w_size,
                             std::size_t y_size, Forward fast_fwd, Forward ref_fwd,
                             Backward fast_bwd, Backward ref_bwd, uint64_t seed) {
  INFO(describe(g));
  const Buffers in = random_buffers(g, x_size, w_size, y_size, seed);
  for (const bool with_bias : {true, false}) {
    std::vector<float> y_fast(y_size, 7.0f), y_ref(y_size, -7.0f);
    const float* b = with_bias ? in.b.data() : nullptr;
    fast_fwd(in.x.data(), in.w.data(), b, y_fast.data(), g);
    ref_fwd(in.x.data(), in.w.data(), b, y_ref.data(), g);
    INFO("forward, bias " << with_bias);
    CHECK(relative_error(y_fast, y_ref) < 1e-4);
  }
  Buffers fast = in, ref = in;
  fast_bwd(in.x.data(), in.w.data(), in.dy.data(), fast.dx.data(), fast.dw.data(), fast.db.data(),
           g);
  ref_bwd(in.x.data(), in.w.data(), in.dy.data(), ref.dx.data(), ref.dw.data(), ref.db.data(), g);
  CHECK(relative_error(fast.dx, ref.dx) < 1e-4);
  CHECK(relative_error(fast.dw, ref.dw) < 1e-4);
  CHECK(relative_error(fast.db, ref.db) < 1e-4);
  // The additions really happened (not an assignment that happens to match a zeroed oracle).
  CHECK(relative_error(fast.dx, in.dx) > 1e-3);

  Buffers dx_only = in;
  fast_bwd(in.x.data(), in.w.data(), in.dy.data(), dx_only.dx.data(), nullptr, nullptr, g);
  CHECK(relative_error(dx_only.dx, ref.dx) < 1e-4);
  Buffers dw_only = in;
  fast_bwd(in.x.data(), in.w.data(), in.dy.data(), nullptr, dw_only.dw.data(), nullptr, g);
  CHECK(relative_error(dw_only.dw, ref.dw) < 1e-4);
}

void check_conv2d(const ConvGeometry& g, uint64_t seed) {
  const auto x_size = static_cast<std::size_t>(g.N) * g.C * g.H * g.W;
  const auto w_size = static_cast<std::size_t>(g.O) * g.C * g.K * g.K;
  const auto y_size = static_cast<std::size_t>(g.N) * g.O * g.OH * g.OW;
  check_against_reference(g, x_size, w_size, y_size, conv2d_forward_tiled,
                          conv2d_forward_reference, conv2d_backward_tiled,
                          conv2d_backward_reference, seed);
}

void check_transpose(const ConvGeometry& g, uint64_t seed) {
  const auto x_size = static_cast<std::size_t>(g.N) * g.C * g.H * g.W;
  const auto w_size = static_cast<std::size_t>(g.C) * g.O * g.K * g.K;
  const auto y_size = static_cast<std::size_t>(g.N) * g.O * g.OH * g.OW;
  check_against_reference(g, x_size, w_size, y_size, conv_transpose2d_forward_gemm,
                          conv_transpose2d_forward_reference, conv_transpose2d_backward_gemm,
                          conv_transpose2d_backward_reference, seed);
}

}  // namespace

TEST_CASE("nn: tiled conv2d matches the reference kernel on many shapes", "[nn][conv][fast]") {
  const std::vector<ConvGeometry> cases = {
      //            N  C   H    W   O  K  s  p  d
      conv_geometry(1, 3, 7, 9, 5, 3, 1, 1, 1),        // odd sizes, RGB
      conv_geometry(2, 4, 13, 11, 8, 3, 1, 1, 1),      // 4-channel early fusion input
      conv_geometry(2, 5, 12, 10, 6, 3, 2, 1, 1),      // stride 2
      conv_geometry(1, 3, 11, 10, 4, 3, 3, 0, 1),      // stride 3, no padding
      conv_geometry(1, 3, 9, 9, 4, 3, 1, 2, 2),        // dilation 2
      conv_geometry(2, 3, 10, 9, 4, 3, 2, 2, 2),       // dilation + stride
      conv_geometry(3, 8, 6, 7, 16, 1, 1, 0, 1),       // 1x1 (direct, no unfolding)
      conv_geometry(2, 6, 5, 8, 3, 1, 2, 0, 1),        // 1x1 stride 2
      conv_geometry(1, 4, 5, 6, 3, 1, 1, 1, 1),        // 1x1 with padding
      conv_geometry(1, 2, 10, 17, 3, 5, 1, 2, 1),      // 5x5
      conv_geometry(1, 2, 6, 6, 3, 3, 1, 3, 1),        // padding beyond the kernel's reach
      conv_geometry(1, 3, 4, 4, 2, 3, 1, 0, 1),        // tiny output
      conv_geometry(1, 1, 1, 1, 3, 1, 1, 0, 1),        // single pixel
      conv_geometry(1, 32, 80, 200, 8, 3, 1, 1, 1),    // many row tiles per image
      conv_geometry(4, 4, 32, 104, 16, 3, 1, 1, 1),    // U-Net first layer, batch 4
      conv_geometry(1, 64, 16, 52, 128, 3, 1, 1, 1),   // deep, wide, non-square
      conv_geometry(3, 16, 3, 200, 5, 3, 1, 1, 1),     // fewer rows than threads want tiles
      conv_geometry(2, 64, 8, 9, 128, 3, 1, 1, 1),     // weight grad split by output rows
      conv_geometry(1, 56, 7, 12, 131, 3, 2, 1, 1),    // the same, odd O, stride 2
  };
  uint64_t seed = 1;
  for (const int threads : {1, 2})
    for (const ConvGeometry& g : cases) {
      set_num_threads(threads);
      INFO("threads " << threads);
      check_conv2d(g, seed++);
    }
  set_num_threads(0);
}

TEST_CASE("nn: GEMM transposed conv matches the reference kernel", "[nn][conv][fast]") {
  const std::vector<ConvGeometry> cases = {
      //                 N  C   H    W   O  K  s  p  d op
      transpose_geometry(2, 6, 5, 7, 4, 2, 2, 0, 1, 0),     // the U-Net up-conv, odd sizes
      transpose_geometry(1, 3, 4, 4, 5, 3, 3, 0, 1, 0),     // 3x3 stride 3
      transpose_geometry(3, 4, 3, 5, 2, 1, 1, 0, 1, 0),     // 1x1
      transpose_geometry(1, 16, 100, 130, 64, 2, 2, 0, 1, 0),  // many row tiles
      transpose_geometry(4, 64, 8, 26, 32, 2, 2, 0, 1, 0),  // U-Net bottleneck shape, batch 4
  };
  uint64_t seed = 100;
  for (const int threads : {1, 2})
    for (const ConvGeometry& g : cases) {
      set_num_threads(threads);
      INFO("threads " << threads);
      REQUIRE(conv_transpose2d_gemm_supported(g));
      check_transpose(g, seed++);
    }
  set_num_threads(0);
  // Overlapping or padded geometries are not a plain GEMM + scatter: the dispatcher falls back.
  CHECK_FALSE(conv_transpose2d_gemm_supported(transpose_geometry(1, 3, 5, 5, 2, 3, 2, 1, 1, 1)));
  CHECK_FALSE(conv_transpose2d_gemm_supported(transpose_geometry(1, 3, 5, 5, 2, 2, 2, 1, 1, 0)));
  CHECK_FALSE(conv_transpose2d_gemm_supported(transpose_geometry(1, 3, 5, 5, 2, 2, 2, 0, 2, 0)));
}

TEST_CASE("nn: dispatchers agree with the reference, also for fallback geometries",
          "[nn][conv][fast]") {
  const ConvGeometry conv = conv_geometry(2, 3, 9, 8, 4, 3, 2, 1, 1);
  check_against_reference(conv, 2 * 3 * 9 * 8, 4 * 3 * 9, 2 * 4 * conv.OH * conv.OW,
                          conv2d_forward, conv2d_forward_reference, conv2d_backward,
                          conv2d_backward_reference, 7);
  for (const ConvGeometry& g : {transpose_geometry(2, 3, 5, 6, 4, 2, 2, 0, 1, 0),
                                transpose_geometry(1, 3, 5, 5, 2, 3, 2, 1, 1, 1)}) {
    const auto x_size = static_cast<std::size_t>(g.N) * g.C * g.H * g.W;
    const auto w_size = static_cast<std::size_t>(g.C) * g.O * g.K * g.K;
    const auto y_size = static_cast<std::size_t>(g.N) * g.O * g.OH * g.OW;
    check_against_reference(g, x_size, w_size, y_size, conv_transpose2d_forward,
                            conv_transpose2d_forward_reference, conv_transpose2d_backward,
                            conv_transpose2d_backward_reference, 8);
  }
}

TEST_CASE("nn: fast conv kernels are deterministic for a thread count", "[nn][conv][fast]") {
  const ConvGeometry g = conv_geometry(4, 16, 20, 60, 24, 3, 1, 1, 1);
  const auto x_size = static_cast<std::size_t>(g.N) * g.C * g.H * g.W;
  const auto w_size = static_cast<std::size_t>(g.O) * g.C * 9;
  const auto y_size = static_cast<std::size_t>(g.N) * g.O * g.OH * g.OW;
  set_num_threads(2);
  const Buffers in = random_buffers(g, x_size, w_size, y_size, 42);
  Buffers first = in, second = in;
  conv2d_backward_tiled(in.x.data(), in.w.data(), in.dy.data(), first.dx.data(), first.dw.data(),
                        first.db.data(), g);
  conv2d_backward_tiled(in.x.data(), in.w.data(), in.dy.data(), second.dx.data(),
                        second.dw.data(), second.db.data(), g);
  CHECK(first.dx == second.dx);
  CHECK(first.dw == second.dw);
  CHECK(first.db == second.db);
  set_num_threads(0);
}

TEST_CASE("nn: large buffers are aligned and reused from the pool", "[nn][allocator]") {
  const std::size_t n = (std::size_t{3} << 20) + 123;  // 12 MiB + a bit: a huge-page buffer
  float* first = alloc_floats(n);
  REQUIRE(reinterpret_cast<std::uintptr_t>(first) % (std::size_t{2} << 20) == 0);
  first[0] = 1.0f;
  first[n - 1] = 2.0f;
  free_floats(first, n);
  const PoolStats before = pool_stats();
  float* second = alloc_floats(n);
  const PoolStats after = pool_stats();
  if (const char* env = std::getenv("ROADFUSE_POOL"); !(env && std::string(env) == "0")) {
    CHECK(second == first);
    CHECK(after.reused_allocations == before.reused_allocations + 1);
    CHECK(after.fresh_allocations == before.fresh_allocations);
  }
  // A much smaller request does not take the big buffer (it would pin 12 MiB for 1 MiB).
  float* small = alloc_floats(std::size_t{1} << 18);
  CHECK(small != second);
  REQUIRE(reinterpret_cast<std::uintptr_t>(small) % 64 == 0);
  free_floats(small, std::size_t{1} << 18);
  free_floats(second, n);
  float* tiny = alloc_floats(3);
  REQUIRE(reinterpret_cast<std::uintptr_t>(tiny) % 64 == 0);
  free_floats(tiny, 3);
  CHECK(alloc_floats(0) == nullptr);
  release_pooled_buffers();
  CHECK(pool_stats().pooled_bytes == 0);
}

// Exact-size pooling would keep every idle buffer forever; on a miss the pool gives idle memory
// back first, so it never holds much more than the most memory ever live at once (plus an
// allowance of max(256 MiB, 1/8 of that)). The buffers are never written: address space only.
TEST_CASE("nn: the buffer pool gives idle memory back on a miss", "[nn][allocator]") {
  if (const char* env = std::getenv("ROADFUSE_POOL"); env && std::string(env) == "0") return;
  release_pooled_buffers();
  const std::size_t mib = std::size_t{1} << 20;
  const std::size_t n = 64 * mib / sizeof(float);
  std::vector<float*> buffers;
  for (int i = 0; i < 8; ++i) buffers.push_back(alloc_floats(n));
  for (float* p : buffers) free_floats(p, n);
  CHECK(pool_stats().pooled_bytes == 8 * 64 * mib);
  // A same-size request is served from the pool ...
  float* again = alloc_floats(n);
  CHECK(pool_stats().pooled_bytes == 7 * 64 * mib);
  free_floats(again, n);
  // ... a new size misses: keeping all 512 MiB idle would hold 832 MiB, more than the 512 MiB
  // peak plus the 256 MiB allowance, so idle buffers go back to the OS first.
  const std::size_t m = 320 * mib / sizeof(float);
  float* other = alloc_floats(m);
  const PoolStats after = pool_stats();
  CHECK(after.live_bytes == 320 * mib);
  CHECK(after.pooled_bytes < 8 * 64 * mib);
  CHECK(after.pooled_bytes + after.live_bytes <= (512 + 256) * mib);
  free_floats(other, m);
  release_pooled_buffers();
  CHECK(pool_stats().pooled_bytes == 0);
}

// The reference conv followed by a ReLU: the oracle of the fused forward kernel.
void conv2d_relu_forward_reference(const float* x, const float* w, const float* b, float* y,
                                   const ConvGeometry& g) {
  conv2d_forward_reference(x, w, b, y, g);
  const std::size_t n = static_cast<std::size_t>(g.N) * g.O * g.OH * g.OW;
  for (std::size_t i = 0; i < n; ++i) y[i] = std::max(y[i], 0.0f);
}

TEST_CASE("nn: fused conv2d + ReLU forward kernels match the reference", "[nn][conv][fast]") {
  const std::vector<ConvGeometry> cases = {
      conv_geometry(1, 3, 7, 9, 5, 3, 1, 1, 1),       // RGB, odd sizes
      conv_geometry(2, 4, 13, 11, 8, 3, 1, 1, 1),     // 4 channels, batch 2
      conv_geometry(2, 5, 12, 10, 6, 3, 2, 1, 1),     // stride 2
      conv_geometry(3, 8, 6, 7, 16, 1, 1, 0, 1),      // 1x1
      conv_geometry(1, 32, 80, 200, 8, 3, 1, 1, 1),   // many row tiles
      conv_geometry(2, 64, 8, 9, 128, 3, 1, 1, 1),    // deep
  };
  uint64_t seed = 900;
  for (const int threads : {1, 2})
    for (const ConvGeometry& g : cases) {
      set_num_threads(threads);
      INFO("threads " << threads << " " << describe(g));
      const auto x_size = static_cast<std::size_t>(g.N) * g.C * g.H * g.W;
      const auto w_size = static_cast<std::size_t>(g.O) * g.C * g.K * g.K;
      const auto y_size = static_cast<std::size_t>(g.N) * g.O * g.OH * g.OW;
      const Buffers in = random_buffers(g, x_size, w_size, y_size, seed++);
      for (const Forward fast : {conv2d_relu_forward_tiled, conv2d_relu_forward})
        for (const bool with_bias : {true, false}) {
          std::vector<float> y_fast(y_size, 7.0f), y_ref(y_size, -7.0f);
          const float* b = with_bias ? in.b.data() : nullptr;
          fast(in.x.data(), in.w.data(), b, y_fast.data(), g);
          conv2d_relu_forward_reference(in.x.data(), in.w.data(), b, y_ref.data(), g);
          INFO("bias " << with_bias);
          CHECK(relative_error(y_fast, y_ref) < 1e-4);
          // The ReLU really clamped: about half the outputs are exactly 0.
          const auto zeros = std::count(y_fast.begin(), y_fast.end(), 0.0f);
          CHECK(zeros > static_cast<long>(y_size / 5));
          CHECK(*std::min_element(y_fast.begin(), y_fast.end()) == 0.0f);
        }
    }
  set_num_threads(0);
}

namespace {

}  // namespace

// The op against the composition it replaces: same outputs, same gradients for the input, the
// weight and the bias, with an upstream gradient that reaches every output.
TEST_CASE("nn: conv2d_relu matches relu(conv2d) forward and backward", "[nn][conv][fast]") {
  struct Shape4 {
    int N, C, H, W, O, K;
    Conv2dOptions o;
    bool bias;
  };
  const std::vector<Shape4> shapes = {
      {1, 3, 9, 11, 4, 3, {1, 1, 1}, true},
      {2, 4, 16, 20, 8, 3, {1, 1, 1}, true},
      {2, 5, 10, 9, 6, 3, {2, 1, 1}, false},
      {1, 6, 7, 8, 3, 1, {}, true},
      {4, 16, 12, 40, 32, 3, {1, 1, 1}, true},
      {1, 64, 8, 10, 128, 3, {1, 1, 1}, true},
  };
  Rng rng(77);
  for (const int threads : {1, 2})
    for (const Shape4& s : shapes) {
      set_num_threads(threads);
      INFO("threads " << threads << " N" << s.N << " C" << s.C << " " << s.H << "x" << s.W
                      << " O" << s.O << " K" << s.K << " s" << s.o.stride);
      Tensor x = random_tensor({s.N, s.C, s.H, s.W}, rng).set_requires_grad(true);
      Tensor w = random_tensor({s.O, s.C, s.K, s.K}, rng).set_requires_grad(true);
      Tensor b = s.bias ? random_tensor({s.O}, rng).set_requires_grad(true) : Tensor();
      // Two independent copies of the leaves, so each path collects its own gradients.
      Tensor x2 = x.detach().set_requires_grad(true), w2 = w.detach().set_requires_grad(true);
      Tensor b2 = s.bias ? b.detach().set_requires_grad(true) : Tensor();
      // One path at a time: backward runs (and clears) the whole tape.
      const Tensor fused = conv2d_relu(x, w, b, s.o);
      const Tensor upstream = random_tensor(fused.shape(), rng);
      sum(mul(fused, upstream)).backward();
      const Tensor composed = relu(conv2d(x2, w2, b2, s.o));
      sum(mul(composed, upstream)).backward();
      REQUIRE(fused.shape() == composed.shape());
      CHECK(relative_error(fused, composed) < 1e-5);
      CHECK(relative_error(x.grad_tensor(), x2.grad_tensor()) < 1e-5);
      CHECK(relative_error(w.grad_tensor(), w2.grad_tensor()) < 1e-5);
      if (s.bias) CHECK(relative_error(b.grad_tensor(), b2.grad_tensor()) < 1e-5);
      // Gradients are masked, not zero: some input gradient is nonzero.
      CHECK(x.grad_tensor().vec().cwiseAbs().maxCoeff() > 1e-3f);
    }
  set_num_threads(0);
}

// Below the work threshold a conv runs on one thread, so 1 and 2 threads give the same bits
// (with 2 threads the weight gradient would be summed from two partials).
TEST_CASE("nn: tiny convs run on one thread", "[nn][conv][fast]") {
  const ConvGeometry g = conv_geometry(2, 3, 6, 7, 4, 3, 1, 1, 1);
  const auto x_size = static_cast<std::size_t>(g.N) * g.C * g.H * g.W;
  const auto w_size = static_cast<std::size_t>(g.O) * g.C * 9;
  const auto y_size = static_cast<std::size_t>(g.N) * g.O * g.OH * g.OW;
  const Buffers in = random_buffers(g, x_size, w_size, y_size, 4242);
  std::vector<Buffers> results;
  for (const int threads : {1, 2}) {
    set_num_threads(threads);
    Buffers out = in;
    conv2d_backward_tiled(in.x.data(), in.w.data(), in.dy.data(), out.dx.data(), out.dw.data(),
                          out.db.data(), g);
    results.push_back(out);
  }
  set_num_threads(0);
  CHECK(results[0].dw == results[1].dw);
  CHECK(results[0].dx == results[1].dx);
}

// Stride-1 shapes for the direct kernel: narrow rows (one 16-lane vector spans several output
// rows), widths around the micro-tile's 48 pixels, output channels that are not a multiple of
// its 8, reductions longer than one 8192-step pass, dilation, padding 0..3 and 1x1 / 5x5 kernels.
TEST_CASE("nn: direct conv2d matches the reference kernel on many shapes", "[nn][conv][fast]") {
  const std::vector<ConvGeometry> cases = {
      //            N  C   H    W   O  K  s  p  d
      conv_geometry(1, 3, 7, 9, 5, 3, 1, 1, 1),        // odd sizes, RGB
      conv_geometry(2, 4, 13, 11, 8, 3, 1, 1, 1),      // 4-channel input
      conv_geometry(1, 3, 9, 9, 4, 3, 1, 2, 2),        // dilation 2
      conv_geometry(3, 8, 6, 7, 16, 1, 1, 0, 1),       // 1x1
      conv_geometry(1, 4, 5, 6, 3, 1, 1, 1, 1),        // 1x1 with padding
      conv_geometry(1, 2, 10, 17, 3, 5, 1, 2, 1),      // 5x5
      conv_geometry(1, 2, 6, 6, 3, 3, 1, 3, 1),        // padding beyond the kernel's reach
      conv_geometry(1, 3, 4, 4, 2, 3, 1, 0, 1),        // tiny output, no padding
      conv_geometry(1, 1, 1, 1, 3, 1, 1, 0, 1),        // single pixel
      conv_geometry(2, 5, 9, 1, 9, 3, 1, 1, 1),        // one column: a vector spans 5 rows
      conv_geometry(1, 6, 11, 3, 17, 3, 1, 1, 1),      // Wp 5
      conv_geometry(2, 7, 5, 46, 12, 3, 1, 1, 1),      // Wp 48 = the micro-tile width
      conv_geometry(1, 9, 6, 47, 10, 3, 1, 1, 1),      // one pixel more than a micro-tile row
      conv_geometry(1, 40, 9, 30, 24, 3, 1, 1, 1),     // 360 reduction steps
      conv_geometry(1, 1000, 4, 7, 10, 3, 1, 1, 1),   // 9000 steps: two passes over the output
      conv_geometry(1, 12, 4, 6, 1000, 3, 1, 1, 1),   // the same in the input gradient
      conv_geometry(1, 64, 16, 52, 128, 3, 1, 1, 1),   // deep, wide, non-square
      conv_geometry(4, 4, 32, 104, 16, 3, 1, 1, 1),    // U-Net first layer, batch 4
      conv_geometry(1, 32, 80, 200, 8, 3, 1, 1, 1),    // many row tiles per image
      conv_geometry(3, 16, 3, 200, 5, 3, 1, 1, 1),     // fewer rows than threads want tiles
      conv_geometry(2, 64, 8, 9, 131, 3, 1, 1, 1),     // odd O
      conv_geometry(1, 131, 5, 9, 200, 3, 1, 1, 1),    // weights over the L2 block: 3 passes,
                                                       // also in the input gradient
  };
  uint64_t seed = 500;
  for (const int threads : {1, 2})
    for (const ConvGeometry& g : cases) {
      set_num_threads(threads);
      INFO("threads " << threads);
      REQUIRE(conv2d_direct_supported(g) == CONV2D_DIRECT_EXPECTED);
      const auto x_size = static_cast<std::size_t>(g.N) * g.C * g.H * g.W;
      const auto w_size = static_cast<std::size_t>(g.O) * g.C * g.K * g.K;
      const auto y_size = static_cast<std::size_t>(g.N) * g.O * g.OH * g.OW;
      check_against_reference(g, x_size, w_size, y_size, conv2d_forward_direct,
                              conv2d_forward_reference, conv2d_backward_direct,
                              conv2d_backward_reference, seed++);
      // The fused ReLU variant, and the output does not depend on the thread count (a property
      // of the direct kernel; the tiled fallback of a build without AVX-512 does not have it).
      const Buffers in = random_buffers(g, x_size, w_size, y_size, seed++);
      std::vector<float> y_fast(y_size, 7.0f), y_ref(y_size, -7.0f), y_one(y_size, 3.0f);
      conv2d_relu_forward_direct(in.x.data(), in.w.data(), in.b.data(), y_fast.data(), g);
      conv2d_relu_forward_reference(in.x.data(), in.w.data(), in.b.data(), y_ref.data(), g);
      CHECK(relative_error(y_fast, y_ref) < 1e-4);
      set_num_threads(1);
      conv2d_relu_forward_direct(in.x.data(), in.w.data(), in.b.data(), y_one.data(), g);
      if (CONV2D_DIRECT_EXPECTED) CHECK(y_one == y_fast);
    }
  set_num_threads(0);
  CHECK_FALSE(conv2d_direct_supported(conv_geometry(1, 3, 9, 9, 4, 3, 2, 1, 1)));
}

// The direct kernels sum each output in one order whatever the thread count: forward, input and
// weight gradients are bit-identical on 1 and 2 threads (the tiled kernels only promise this
// for a fixed thread count). Only in builds that have the direct kernel.
#if defined(__AVX512F__)
TEST_CASE("nn: direct conv2d gives the same bits on 1 and 2 threads", "[nn][conv][fast]") {
  const ConvGeometry g = conv_geometry(4, 16, 20, 60, 24, 3, 1, 1, 1);
  const auto x_size = static_cast<std::size_t>(g.N) * g.C * g.H * g.W;
  const auto w_size = static_cast<std::size_t>(g.O) * g.C * 9;
  const auto y_size = static_cast<std::size_t>(g.N) * g.O * g.OH * g.OW;
  const Buffers in = random_buffers(g, x_size, w_size, y_size, 4343);
  std::vector<Buffers> grads;
  std::vector<std::vector<float>> outputs;
  for (const int threads : {1, 2}) {
    set_num_threads(threads);
    Buffers out = in;
    conv2d_backward_direct(in.x.data(), in.w.data(), in.dy.data(), out.dx.data(), out.dw.data(),
                           out.db.data(), g);
    grads.push_back(out);
    std::vector<float> y(y_size);
    conv2d_forward_direct(in.x.data(), in.w.data(), in.b.data(), y.data(), g);
    outputs.push_back(y);
  }
  set_num_threads(0);
  CHECK(outputs[0] == outputs[1]);
  CHECK(grads[0].dx == grads[1].dx);
  CHECK(grads[0].dw == grads[1].dw);
  CHECK(grads[0].db == grads[1].db);
  CHECK(grads[0].dw != in.dw);
}
#endif
