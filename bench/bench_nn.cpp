// bench_nn: speed of the nn engine on the thesis U-Nets, as JSON lines (one object per figure).
//
//   bench_nn [--threads T] [--reps R] [--layers] [--models early16,early32,...]
//            [--passes train,infer] [--bases 16,32,64] [--no-gemm] [--kernels]
//            [--batch N (4)] [--precision fp32|bf16] [--export-onnx DIR]
//
// First an Eigen sgemm 2048^2 on T threads gives the machine's GEMM rate for this run, then a
// vfmadd231ps loop on every thread its fp32 FMA peak; every figure then reports seconds (median
// of R timed repetitions after one warm-up), images/s, GFLOP/s and GFLOP/s as a share of the FMA
// peak (`peak_share`; `share_of` names the peak). FLOPs count only convolutions (2*MACs), with a
// training step counted as 3x the forward FLOPs, the same convention as bench/torch_unet.py.
//
// Per layer (--layers): every 3x3 conv shape of the U-Net at batch 4, 128x416, for each base,
// forward and backward (dx + dw + db), through the dispatchers (with --kernels also each
// kernel alone: reference, tiled, direct; dx and dw separately); in fp32 also Winograd
// (nn/conv_winograd.h, the tiles train.conv_algorithm runs) (forward, backward, dx, dw, "algorithm":"winograd", GFLOP/s counted as the direct
// FLOPs / time, "rel_diff" its largest difference from the dispatcher's result relative to the
// result's largest magnitude); the 2x2 stride-2 transposed convs; the max-pools.
// Whole models (--models): a training step (forward, BCE with logits, backward, nn::Adam) and
// an inference forward pass of fusion::FusionModel, the network `roadfuse train` runs. It
// initialises in PyTorch's module order, and the inputs are drawn after the weights from the same
// seed, so its losses match bench/torch_unet.py's digit for digit, which checks that both sides
// run the same network. The last line of a model run carries the process's peak RSS.
// --precision bf16 runs the convs in bf16 mixed precision (nn/precision.h, train.precision) and
// measures, after the FMA peak, the vdpbf16ps peak on T threads: the bf16 rows' peak_share is of
// that one.
// --export-onnx DIR writes, instead of timing, each --models network as DIR/<name>.onnx
// (fusion/onnx_export.h, 128x416, dynamic batch) with the benchmark's input (DIR/<name>.<input>.npy
// per ONNX input, --batch images) and DIR/<name>.json naming them, with the forward's FLOPs per
// image and our first logit; bench/ort_infer.js times them in ONNX Runtime (bench/compare.sh).
#include <sys/resource.h>

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#if defined(__AVX512F__) || defined(__AVX2__)
#include <immintrin.h>
#endif

#include <nlohmann/json.hpp>

#include "data/npy.h"
#include "fusion/model.h"
#include "fusion/onnx_export.h"
#include "fusion/summary.h"
#include "nn/allocator_stats.h"
#include "nn/atomic_file.h"
#include "nn/autograd.h"
#include "nn/conv_direct.h"
#include "nn/conv_fast.h"
#include "nn/conv_kernels.h"
#include "nn/conv_winograd.h"
#include "nn/ops.h"
#include "nn/optim.h"
#include "nn/precision.h"
#include "nn/rng.h"
#include "nn/tensor.h"
#include "nn/threads.h"

using namespace roadfuse;
using nn::Tensor;

namespace {

constexpr int kHeight = 128, kWidth = 416, kDepth = 4;
int g_batch = 4;  // --batch

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// Runs `body` once to warm up (unless already warm), then `reps` timed times; the median.
double time_median(int reps, const std::function<void()>& body, bool warmup = true) {
  if (warmup) body();
  std::vector<double> times;
  for (int r = 0; r < reps; ++r) {
    const double t0 = now_seconds();
    body();
    times.push_back(now_seconds() - t0);
  }
  return median(times);
}

double peak_rss_mb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;  // ru_maxrss is in KiB on Linux
}

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

double g_gemm_peak = 0.0;
// What peak_share divides by: the FMA peak (fp32) or the vdpbf16ps peak (bf16); the GEMM rate
// where the build has no FMA loop; 0 (shares 0) with --no-gemm.
double g_share_peak = 0.0;
std::string g_share_of = "none";
nn::Precision g_precision = nn::Precision::fp32;  // --precision fp32 | bf16
bool g_kernels = false;  // --kernels: also time each conv kernel, not only the dispatcher

void emit(const std::string& kind, const std::string& name, const std::string& pass,
          double seconds, double gflop, const std::string& extra = "") {
  const double gflops = seconds > 0 ? gflop / seconds : 0.0;
  std::printf(
      "{\"side\":\"ours\",\"kind\":\"%s\",\"name\":\"%s\",\"pass\":\"%s\",\"seconds\":%.6f,"
      "\"images_per_s\":%.3f,\"gflop\":%.4f,\"gflops\":%.2f,\"peak_share\":%.4f,"
      "\"share_of\":\"%s\",\"batch\":%d,\"precision\":\"%s\"%s}\n",
      kind.c_str(), name.c_str(), pass.c_str(), seconds, g_batch / seconds, gflop, gflops,
      g_share_peak > 0 ? gflops / g_share_peak : 0.0, g_share_of.c_str(), g_batch,
      nn::precision_name(g_precision), extra.c_str());
  std::fflush(stdout);
}

double measure_gemm_peak() {
  const int n = 2048;
  Eigen::MatrixXf a = Eigen::MatrixXf::Random(n, n), b = Eigen::MatrixXf::Random(n, n);
  Eigen::MatrixXf c(n, n);
  Eigen::setNbThreads(nn::num_threads());
  c.noalias() = a * b;  // warm-up
  double best = 1e30;
  for (int r = 0; r < 5; ++r) {
    const double t0 = now_seconds();
    c.noalias() = a * b;
    best = std::min(best, now_seconds() - t0);
  }
  const double gflop = 2.0 * n * n * n * 1e-9;
  const double gflops = gflop / best;
  std::printf(
      "{\"side\":\"ours\",\"kind\":\"gemm\",\"name\":\"sgemm2048\",\"pass\":\"forward\","
      "\"seconds\":%.6f,\"gflop\":%.4f,\"gflops\":%.2f,\"threads\":%d,\"checksum\":%.3f}\n",
      best, gflop, gflops, nn::num_threads(), static_cast<double>(c(0, 0)));
  std::fflush(stdout);
  return gflops;
}

// The fp32 FMA peak on all threads: each thread runs 12 independent accumulator chains of
// vfmadd231ps (enough to cover its latency on two FMA pipes), on zmm registers where the build
// has AVX-512 (16 lanes x 2 = 32 FLOP per instruction), else ymm with AVX2 + FMA (16 FLOP).
#if defined(__AVX512F__)
constexpr const char* kFmaWidth = "zmm";
constexpr int kFmaLanes = 16;
__attribute__((noinline)) float fma_chains(int64_t iterations) {
  __m512 acc[12];
  for (int i = 0; i < 12; ++i) acc[i] = _mm512_set1_ps(static_cast<float>(i));
  const __m512 a = _mm512_set1_ps(1.0f);
  __m512 b = _mm512_setzero_ps();
  for (int64_t it = 0; it < iterations; ++it) {
#pragma GCC unroll 12
    for (int i = 0; i < 12; ++i) acc[i] = _mm512_fmadd_ps(a, b, acc[i]);
    __asm__ volatile("" : "+v"(b));  // keeps the loop from being folded
  }
  __m512 sum = acc[0];
  for (int i = 1; i < 12; ++i) sum = _mm512_add_ps(sum, acc[i]);
  return _mm512_reduce_add_ps(sum);
}
#elif defined(__AVX2__) && defined(__FMA__)
constexpr const char* kFmaWidth = "ymm";
constexpr int kFmaLanes = 8;
__attribute__((noinline)) float fma_chains(int64_t iterations) {
  __m256 acc[12];
  for (int i = 0; i < 12; ++i) acc[i] = _mm256_set1_ps(static_cast<float>(i));
  const __m256 a = _mm256_set1_ps(1.0f);
  __m256 b = _mm256_setzero_ps();
  for (int64_t it = 0; it < iterations; ++it) {
#pragma GCC unroll 12
    for (int i = 0; i < 12; ++i) acc[i] = _mm256_fmadd_ps(a, b, acc[i]);
    __asm__ volatile("" : "+x"(b));  // keeps the loop from being folded
  }
  __m256 sum = acc[0];
  for (int i = 1; i < 12; ++i) sum = _mm256_add_ps(sum, acc[i]);
  float lanes[8];
  _mm256_storeu_ps(lanes, sum);
  float total = 0.0f;
  for (const float lane : lanes) total += lane;
  return total;
}
#else
constexpr const char* kFmaWidth = "none";
constexpr int kFmaLanes = 0;
#endif

// The fp32 FMA peak (GFLOP/s) against which fp32 rows report their share, as a "fma_peak" line
// naming the register width; 0 (and no line) in a build without AVX2 + FMA.
double measure_fma_peak() {
#if defined(__AVX512F__) || (defined(__AVX2__) && defined(__FMA__))
  const int threads = nn::num_threads();
  const int64_t iterations = 20'000'000;
  double best = 1e30;
  float checksum = 0.0f;
  for (int r = 0; r < 3; ++r) {
    const double t0 = now_seconds();
#pragma omp parallel num_threads(threads) reduction(+ : checksum)
    checksum += fma_chains(iterations);
    best = std::min(best, now_seconds() - t0);
  }
  const double gflop = 2.0 * kFmaLanes * 12.0 * static_cast<double>(iterations) * threads * 1e-9;
  const double gflops = gflop / best;
  std::printf(
      "{\"side\":\"ours\",\"kind\":\"fma_peak\",\"name\":\"vfmadd231ps\",\"pass\":\"forward\","
      "\"seconds\":%.6f,\"gflop\":%.4f,\"gflops\":%.2f,\"threads\":%d,\"width\":\"%s\","
      "\"lanes\":%d,\"chains\":12,\"checksum\":%.1f}\n",
      best, gflop, gflops, threads, kFmaWidth, kFmaLanes, static_cast<double>(checksum));
  std::fflush(stdout);
  return gflops;
#else
  (void)kFmaWidth;
  (void)kFmaLanes;
  return 0.0;
#endif
}

#if defined(__AVX512BF16__)
// The vdpbf16ps peak on all threads: each thread runs 12 independent accumulator chains (enough
// to cover the instruction's latency), each vdpbf16ps 16 lanes x 2 products = 64 FLOP.
__attribute__((noinline)) float dpbf16_chains(int64_t iterations) {
  __m512 acc[12];
  for (int i = 0; i < 12; ++i) acc[i] = _mm512_set1_ps(static_cast<float>(i));
  const __m512bh a = (__m512bh)_mm512_set1_epi32(0x3f803f80);  // (1, 1)
  __m512bh b = (__m512bh)_mm512_set1_epi32(0x00000000);
  for (int64_t it = 0; it < iterations; ++it) {
#pragma GCC unroll 12
    for (int i = 0; i < 12; ++i) acc[i] = _mm512_dpbf16_ps(acc[i], a, b);
    __asm__ volatile("" : "+v"(b));  // keeps the loop from being folded
  }
  __m512 sum = acc[0];
  for (int i = 1; i < 12; ++i) sum = _mm512_add_ps(sum, acc[i]);
  float lanes[16];
  _mm512_storeu_ps(lanes, sum);
  float total = 0.0f;
  for (const float lane : lanes) total += lane;
  return total;
}
#endif

// The bf16 dot-product peak (GFLOP/s) against which --precision bf16 rows report their share;
// 0 (and no line) without AVX-512 BF16.
double measure_dpbf16_peak() {
#if defined(__AVX512BF16__)
  const int threads = nn::num_threads();
  const int64_t iterations = 20'000'000;
  double best = 1e30;
  float checksum = 0.0f;
  for (int r = 0; r < 3; ++r) {
    const double t0 = now_seconds();
#pragma omp parallel num_threads(threads) reduction(+ : checksum)
    checksum += dpbf16_chains(iterations);
    best = std::min(best, now_seconds() - t0);
  }
  const double gflop = 64.0 * 12.0 * static_cast<double>(iterations) * threads * 1e-9;
  const double gflops = gflop / best;
  std::printf(
      "{\"side\":\"ours\",\"kind\":\"dpbf16_peak\",\"name\":\"vdpbf16ps\",\"pass\":\"forward\","
      "\"seconds\":%.6f,\"gflop\":%.4f,\"gflops\":%.2f,\"threads\":%d,\"checksum\":%.1f}\n",
      best, gflop, gflops, threads, static_cast<double>(checksum));
  std::fflush(stdout);
  return gflops;
#else
  return 0.0;
#endif
}

// --- per layer ---

std::vector<float> random_floats(std::size_t n, nn::Rng& rng) {
  std::vector<float> v(n);
  for (float& x : v) x = rng.uniform(-1.0f, 1.0f);
  return v;
}

void bench_conv3x3(int C, int O, int level, int reps, nn::Rng& rng) {
  nn::ConvGeometry g{g_batch, C, kHeight >> level, kWidth >> level, O, 3, 1, 1, 1, 0, 0, 0};
  g.OH = g.H;
  g.OW = g.W;
  const std::size_t xs = std::size_t{1} * g.N * C * g.H * g.W;
  const std::size_t ws = std::size_t{1} * O * C * 9;
  const std::size_t ys = std::size_t{1} * g.N * O * g.OH * g.OW;
  std::vector<float> x = random_floats(xs, rng), w = random_floats(ws, rng),
                     b = random_floats(O, rng), dy = random_floats(ys, rng);
  std::vector<float> y(ys), dx(xs), dw(ws), db(O);
  const double gflop = 2.0 * g.N * O * g.OH * g.OW * C * 9 * 1e-9;
  char name[96];
  std::snprintf(name, sizeof name, "conv3x3_c%d_o%d_%dx%d", C, O, g.H, g.W);
  emit("layer", name, "forward",
       time_median(reps, [&] { nn::conv2d_forward(x.data(), w.data(), b.data(), y.data(), g); }),
       gflop);
  emit("layer", name, "backward", time_median(reps, [&] {
         nn::conv2d_backward(x.data(), w.data(), dy.data(), dx.data(), dw.data(), db.data(), g);
       }),
       2 * gflop);
  if (g_precision == nn::Precision::fp32 && nn::conv2d_winograd_supported(g)) {
    // Winograd (the engine's tiles, kWinogradForwardTile) beside them, at the direct FLOPs (an effective rate). Each row also
    // carries its largest difference from the dispatcher's result, relative to that result's
    // largest magnitude, as a check that the figure is of a correct kernel.
    const auto differs = [](const std::vector<float>& got, const std::vector<float>& want) {
      double diff = 0.0, scale = 0.0;
      for (std::size_t i = 0; i < got.size(); ++i) {
        diff = std::max(diff, std::fabs(double{got[i]} - double{want[i]}));
        scale = std::max(scale, std::fabs(double{want[i]}));
      }
      char text[64];
      std::snprintf(text, sizeof text, ",\"algorithm\":\"winograd\",\"rel_diff\":%.3g",
                    scale > 0 ? diff / scale : diff);
      return std::string(text);
    };
    std::vector<float> y_direct(ys), y_wino(ys);
    nn::conv2d_forward(x.data(), w.data(), b.data(), y_direct.data(), g);
    const double forward = time_median(reps, [&] {
      nn::conv2d_forward_winograd(x.data(), w.data(), b.data(), y_wino.data(), g);
    });
    emit("layer", name, "forward:winograd", forward, gflop, differs(y_wino, y_direct));
    std::vector<float> dx_direct(xs, 0.0f), dw_direct(ws, 0.0f);
    nn::conv2d_backward(x.data(), w.data(), dy.data(), dx_direct.data(), dw_direct.data(), nullptr,
                        g);
    std::vector<float> dx_wino(xs, 0.0f), dw_wino(ws, 0.0f);
    nn::conv2d_backward_winograd(x.data(), w.data(), dy.data(), dx_wino.data(), dw_wino.data(),
                                 nullptr, g);
    emit("layer", name, "backward:winograd", time_median(reps, [&] {
           nn::conv2d_backward_winograd(x.data(), w.data(), dy.data(), dx.data(), dw.data(),
                                        db.data(), g);
         }),
         2 * gflop, differs(dx_wino, dx_direct));
    emit("layer", name, "dx:winograd", time_median(reps, [&] {
           nn::conv2d_backward_winograd(x.data(), w.data(), dy.data(), dx.data(), nullptr,
                                        nullptr, g);
         }),
         gflop, differs(dx_wino, dx_direct));
    emit("layer", name, "dw:winograd", time_median(reps, [&] {
           nn::conv2d_backward_winograd(x.data(), w.data(), dy.data(), nullptr, dw.data(),
                                        nullptr, g);
         }),
         gflop, differs(dw_wino, dw_direct));
  }
  if (!g_kernels) return;
  emit("layer", name, "forward:reference", time_median(reps, [&] {
         nn::conv2d_forward_reference(x.data(), w.data(), b.data(), y.data(), g);
       }),
       gflop);
  emit("layer", name, "backward:reference", time_median(reps, [&] {
         nn::conv2d_backward_reference(x.data(), w.data(), dy.data(), dx.data(), dw.data(),
                                       db.data(), g);
       }),
       2 * gflop);
  emit("layer", name, "forward:tiled", time_median(reps, [&] {
         nn::conv2d_forward_tiled(x.data(), w.data(), b.data(), y.data(), g);
       }),
       gflop);
  emit("layer", name, "backward:tiled", time_median(reps, [&] {
         nn::conv2d_backward_tiled(x.data(), w.data(), dy.data(), dx.data(), dw.data(), db.data(),
                                   g);
       }),
       2 * gflop);
  emit("layer", name, "forward:direct", time_median(reps, [&] {
         nn::conv2d_forward_direct(x.data(), w.data(), b.data(), y.data(), g);
       }),
       gflop);
  emit("layer", name, "dx:direct", time_median(reps, [&] {
         nn::conv2d_backward_direct(x.data(), w.data(), dy.data(), dx.data(), nullptr, nullptr, g);
       }),
       gflop);
  emit("layer", name, "dw:direct", time_median(reps, [&] {
         nn::conv2d_backward_direct(x.data(), w.data(), dy.data(), nullptr, dw.data(), nullptr, g);
       }),
       gflop);
  emit("layer", name, "dx:tiled", time_median(reps, [&] {
         nn::conv2d_backward_tiled(x.data(), w.data(), dy.data(), dx.data(), nullptr, nullptr, g);
       }),
       gflop);
  emit("layer", name, "dw:tiled", time_median(reps, [&] {
         nn::conv2d_backward_tiled(x.data(), w.data(), dy.data(), nullptr, dw.data(), nullptr, g);
       }),
       gflop);
}

void bench_up2x2(int C, int O, int level, int reps, nn::Rng& rng) {
  // From level+1 (C channels) up to level (O channels).
  nn::ConvGeometry g{g_batch, C, kHeight >> (level + 1), kWidth >> (level + 1), O, 2, 2, 0, 1, 0,
                     kHeight >> level, kWidth >> level};
  const std::size_t xs = std::size_t{1} * g.N * C * g.H * g.W;
  const std::size_t ws = std::size_t{1} * C * O * 4;
  const std::size_t ys = std::size_t{1} * g.N * O * g.OH * g.OW;
  std::vector<float> x = random_floats(xs, rng), w = random_floats(ws, rng),
                     b = random_floats(O, rng), dy = random_floats(ys, rng);
  std::vector<float> y(ys), dx(xs), dw(ws), db(O);
  const double gflop = 2.0 * g.N * C * g.H * g.W * O * 4 * 1e-9;
  char name[96];
  std::snprintf(name, sizeof name, "upconv2x2_c%d_o%d_%dx%d", C, O, g.H, g.W);
  emit("layer", name, "forward", time_median(reps, [&] {
         nn::conv_transpose2d_forward(x.data(), w.data(), b.data(), y.data(), g);
       }),
       gflop);
  emit("layer", name, "backward", time_median(reps, [&] {
         nn::conv_transpose2d_backward(x.data(), w.data(), dy.data(), dx.data(), dw.data(),
                                       db.data(), g);
       }),
       2 * gflop);
}

void bench_maxpool(int C, int level, int reps, nn::Rng& rng) {
  const int H = kHeight >> level, W = kWidth >> level;
  Tensor x = Tensor::empty({g_batch, C, H, W}, true);
  for (int64_t i = 0; i < x.numel(); ++i) x.data()[i] = rng.uniform(-1.0f, 1.0f);
  char name[96];
  std::snprintf(name, sizeof name, "maxpool2x2_c%d_%dx%d", C, H, W);
  {
    nn::NoGradGuard no_grad;
    emit("layer", name, "forward", time_median(reps, [&] { nn::max_pool2d(x, 2); }), 0.0);
  }
  emit("layer", name, "train", time_median(reps, [&] {
         x.zero_grad();
         Tensor y = nn::max_pool2d(x, 2);
         nn::sum(y).backward();
       }),
       0.0);
}

void bench_layers(const std::vector<int>& bases, int reps) {
  nn::Rng rng(1);
  for (const int base : bases) {
    for (int level = 0; level <= kDepth; ++level) {
      const int width = base << level;
      if (level == 0) {
        for (const int first_in : {4, 3, 1})  // early fusion; the RGB and LiDAR streams
          bench_conv3x3(first_in, width, level, reps, rng);
      } else {
        bench_conv3x3(width / 2, width, level, reps, rng);  // encoder conv1
      }
      bench_conv3x3(width, width, level, reps, rng);      // encoder/decoder conv2
      if (level < kDepth) {
        bench_conv3x3(2 * width, width, level, reps, rng);  // decoder conv1 after the concat
        bench_up2x2(2 * width, width, level, reps, rng);
        bench_maxpool(width, level, reps, rng);
      }
    }
  }
}

// --- whole models: fusion::FusionModel, the network `roadfuse train` trains ---

// The model of a bench run: early<base> = RGB + ADI in one 4-channel stream,
// late<base> / cross<base> = an RGB and an ADI stream; 128x416 (no padding needed), seed 0.
fusion::ModelOptions bench_model_options(const std::string& topology, int base) {
  fusion::ModelOptions o;
  o.inputs = {"rgb", "adi"};
  o.topology = topology;
  o.base = base;
  o.depth = kDepth;
  o.seed = 0;
  o.precision = g_precision;
  return o;
}

// A bench model with its input and target: the network, the batch both sides feed it and the
// conv FLOPs of one forward pass.
struct BenchModel {
  std::unique_ptr<fusion::FusionModel> model;
  Tensor x, target;
  double gflop = 0.0;  // one forward pass of the batch
  int64_t param_count = 0;
};

BenchModel make_bench_model(const std::string& name) {
  const std::string topology = name.substr(0, name.find_first_of("0123456789"));
  if ((topology != "early" && topology != "late" && topology != "cross") || topology.size() == name.size())
    throw std::invalid_argument("--models: unknown model '" + name +
                                "' (expected early<base>, late<base> or cross<base>)");
  const int base = std::stoi(name.substr(topology.size()));
  BenchModel b;
  b.model = std::make_unique<fusion::FusionModel>(bench_model_options(topology, base));
  fusion::FusionModel& model = *b.model;
  // Conv FLOPs of one forward pass: 2 x the summary's multiply-adds per image, x the batch.
  b.gflop = 2.0 * static_cast<double>(fusion::summarize(model, kHeight, kWidth).total_macs) * g_batch * 1e-9;
  for (const auto& [pname, p] : model.named_parameters()) b.param_count += p.numel();
  // bench/torch_unet.py initialises its model from seed 0 in FusionModel's order and then draws
  // the inputs from the same generator; FusionModel's generator is its own, so skip one draw per
  // weight here: both sides then see the same weights and inputs and print the same losses.
  // The first image's values do not depend on the batch.
  nn::Rng rng(0);
  for (int64_t i = 0; i < b.param_count; ++i) rng.next_u32();
  b.x = Tensor::empty({g_batch, model.input_channels(), kHeight, kWidth});
  b.target = Tensor::empty({g_batch, 1, kHeight, kWidth});
  for (int64_t i = 0; i < b.x.numel(); ++i) b.x.data()[i] = rng.uniform(0.0f, 1.0f);
  for (int64_t i = 0; i < b.target.numel(); ++i) b.target.data()[i] = rng.uniform() < 0.3f ? 1.0f : 0.0f;
  return b;
}

// --export-onnx DIR: the network as DIR/<name>.onnx, its input per ONNX input as .npy and
// DIR/<name>.json: {"name", "onnx", "inputs": [{"name", "file", "shape"}], "height", "width",
// "gflop_per_image", "value" (our first logit of the first image, fp32)}.
void export_bench_model(const std::string& name, const std::string& dir) {
  if (!fusion::onnx_export_available())
    throw std::runtime_error("--export-onnx: this build has no ONNX support (CMake ROADFUSE_ONNX; "
                             "libonnx-dev and libprotobuf-dev, scripts/setup.sh)");
  BenchModel b = make_bench_model(name);
  fusion::FusionModel& model = *b.model;
  fusion::OnnxExportOptions options;
  options.height = kHeight;
  options.width = kWidth;
  options.doc = "roadfuse bench_nn model " + name;
  options.metadata = {{"roadfuse.bench", name}};
  std::filesystem::create_directories(dir);
  const std::string stem = dir + "/" + name;
  nn::write_file_atomic(stem + ".onnx", fusion::export_onnx(model, options));
  float value = 0.0f;
  {
    nn::NoGradGuard no_grad;
    value = fusion::onnx_graph_forward(model, b.x).data()[0];
  }
  nlohmann::json manifest = {{"name", name},
                             {"onnx", name + ".onnx"},
                             {"inputs", nlohmann::json::array()},
                             {"batch", g_batch},
                             {"height", kHeight},
                             {"width", kWidth},
                             {"gflop_per_image", b.gflop / g_batch},
                             {"value", value}};
  for (const auto& in : fusion::onnx_inputs(model)) {
    const Tensor part = in.channel_begin == 0 && in.channel_end == model.input_channels()
                            ? b.x
                            : nn::slice_channels(b.x, in.channel_begin, in.channel_end);
    const std::string file = name + "." + in.name + ".npy";
    data::write_npy(dir + "/" + file, part.shape(), part.data());
    manifest["inputs"].push_back({{"name", in.name}, {"file", file}, {"shape", part.shape()}});
  }
  nn::write_file_atomic(stem + ".json", manifest.dump(2) + "\n");
  std::printf("{\"side\":\"ours\",\"kind\":\"onnx_export\",\"name\":\"%s\",\"onnx\":\"%s.onnx\","
              "\"gflop_per_image\":%.4f,\"value\":%.6f}\n",
              name.c_str(), stem.c_str(), b.gflop / g_batch, static_cast<double>(value));
  std::fflush(stdout);
}

void bench_model(const std::string& name, const std::vector<std::string>& passes, int reps) {
  BenchModel b = make_bench_model(name);
  fusion::FusionModel& model = *b.model;
  const double gflop = b.gflop;
  const nn::NamedTensors named = model.named_parameters();
  const int64_t param_count = b.param_count;
  const Tensor& x = b.x;
  const Tensor& target = b.target;
  auto forward = [&](const Tensor& input) { return model.forward(input); };
  // The backward runs outside the model's forward: the whole step at --precision.
  const nn::PrecisionGuard precision(g_precision);
  for (const std::string& pass : passes) {
    nn::PoolStats before{};
    double seconds = 0.0;
    float loss_value = 0.0f;
    if (pass == "train") {
      nn::AdamOptions options;
      options.lr = 1e-4;
      nn::Adam adam(named, options);
      auto step = [&] {
        adam.zero_grad();
        Tensor loss = nn::binary_cross_entropy_with_logits(forward(x), target);
        loss.backward();
        adam.step();
        loss_value = loss.item();
      };
      // Two warm-up steps: the first sizes the buffer pool, the second settles which sizes the
      // backward needs at once; the timed steps then reuse it (bench/torch_unet.py does the same).
      step();
      step();
      nn::reset_pool_peaks();
      before = nn::pool_stats();
      seconds = time_median(reps, step, /*warmup=*/false);
    } else if (pass == "infer") {
      nn::NoGradGuard no_grad;
      auto infer = [&] { loss_value = forward(x).data()[0]; };
      infer();
      nn::reset_pool_peaks();
      before = nn::pool_stats();
      seconds = time_median(reps, infer, /*warmup=*/false);
    } else {
      throw std::invalid_argument("--passes: unknown pass '" + pass + "' (train or infer)");
    }
    const nn::PoolStats after = nn::pool_stats();
    char extra[480];
    std::snprintf(extra, sizeof extra,
                  ",\"params\":%lld,\"fresh_allocs_per_step\":%.1f,\"fresh_mb_per_step\":%.1f,"
                  "\"pool_mb\":%.1f,\"pool_peak_live_mb\":%.1f,\"pool_peak_held_mb\":%.1f,"
                  "\"peak_rss_mb\":%.1f,\"value\":%.6f",
                  static_cast<long long>(param_count),
                  static_cast<double>(after.fresh_allocations - before.fresh_allocations) / reps,
                  static_cast<double>(after.fresh_bytes - before.fresh_bytes) / reps / 1048576.0,
                  (after.pooled_bytes + after.live_bytes) / 1048576.0,
                  after.peak_live_bytes / 1048576.0, after.peak_held_bytes / 1048576.0, peak_rss_mb(),
                  static_cast<double>(loss_value));
    emit("model", name, pass, seconds, pass == "train" ? 3 * gflop : gflop, extra);
  }
}

}  // namespace

int main(int argc, char** argv) {
  try {
    int threads = 0, reps = 3;
    bool layers = false, gemm = true;
    std::string export_dir;
    std::vector<std::string> models, passes = {"train", "infer"};
    std::vector<int> bases = {16, 32, 64};
    for (int i = 1; i < argc; ++i) {
      const std::string arg = argv[i];
      auto value = [&]() -> std::string {
        if (i + 1 >= argc) throw std::invalid_argument(arg + ": expected a value");
        return argv[++i];
      };
      if (arg == "--threads") threads = std::stoi(value());
      else if (arg == "--reps") reps = std::max(1, std::stoi(value()));
      else if (arg == "--batch") g_batch = std::max(1, std::stoi(value()));
      else if (arg == "--layers") layers = true;
      else if (arg == "--no-gemm") gemm = false;
      else if (arg == "--kernels") g_kernels = true;
      else if (arg == "--precision") g_precision = nn::precision_from_name(value());
      else if (arg == "--models") models = split(value());
      else if (arg == "--export-onnx") export_dir = value();
      else if (arg == "--passes") passes = split(value());
      else if (arg == "--bases") {
        bases.clear();
        for (const std::string& b : split(value())) bases.push_back(std::stoi(b));
      } else if (arg == "--help" || arg == "-h") {
        std::printf(
            "usage: bench_nn [--threads T] [--reps R] [--layers] [--models early16,early32,"
            "early64,late32,cross32] [--passes train,infer] [--bases 16,32,64] [--no-gemm] [--kernels] [--batch N] [--precision fp32|bf16] [--export-onnx DIR]\n");
        return 0;
      } else {
        throw std::invalid_argument("unknown argument '" + arg + "' (see --help)");
      }
    }
    nn::set_num_threads(threads);
    if (g_precision == nn::Precision::bf16 && !nn::bf16_supported())
      throw std::runtime_error("--precision bf16: " + nn::bf16_unsupported_reason());
    if (!export_dir.empty()) {
      if (models.empty()) throw std::invalid_argument("--export-onnx: name the networks with --models");
      for (const std::string& m : models) export_bench_model(m, export_dir);
      return 0;
    }
    if (gemm) {
      // fp32 rows report their share of the FMA peak, bf16 rows of the vdpbf16ps peak; the GEMM
      // rate where the build has no FMA loop.
      g_gemm_peak = measure_gemm_peak();
      g_share_peak = g_gemm_peak;
      g_share_of = "gemm_peak";
      if (const double fma = measure_fma_peak(); fma > 0) {
        g_share_peak = fma;
        g_share_of = "fma_peak";
      }
      if (g_precision == nn::Precision::bf16) {
        g_share_peak = measure_dpbf16_peak();
        g_share_of = "dpbf16_peak";
      }
    }
    if (layers) bench_layers(bases, reps);
    for (const std::string& m : models) bench_model(m, passes, reps);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_nn: error: %s\n", e.what());
    return 1;
  }
}
