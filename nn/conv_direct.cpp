// Direct AVX-512 convolution for stride-1 conv2d: see nn/conv_direct.h for the idea. Tested
// against the reference kernels in tests/test_nn_fast_kernels.cpp.
#include "nn/conv_direct.h"

#include <omp.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <type_traits>
#include <vector>

#include "nn/conv_fast.h"
#include "nn/precision.h"
#include "nn/tensor.h"
#include "nn/threads.h"

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

namespace roadfuse::nn {

#if defined(__AVX512F__)

namespace {

// The bf16 bits of f as vcvtneps2bf16 makes them: round to nearest even, a NaN stays a (quiet)
// NaN, a denormal becomes a zero of its sign.
inline uint16_t bf16_bits(float f) {
  uint32_t u;
  std::memcpy(&u, &f, sizeof u);
  if ((u & 0x7f800000u) == 0) return static_cast<uint16_t>((u >> 16) & 0x8000u);
  if ((u & 0x7fffffffu) > 0x7f800000u) return static_cast<uint16_t>((u >> 16) | 0x0040u);
  u += 0x7fffu + ((u >> 16) & 1u);
  return static_cast<uint16_t>(u >> 16);
}

constexpr int kMR = 8;            // output channels per micro-tile
constexpr int kNV = 3;            // 16-lane vectors per micro-tile row
constexpr int kNR = 16 * kNV;     // output pixels per micro-tile
// Reduction steps per pass over the output tile. Each pass streams the packed weights of all
// output channels for its steps once per micro-tile of pixels, so a pass takes as many steps as
// keep that weight block within kWeightBlockBytes, which stays in a core's L2 (1-2 MiB on AVX-512
// CPUs) beside the slab and the output tile; the accumulators are stored and loaded between
// passes, which gives the same sums. Measured on a 2-core Zen 4 (fp32, bench/README.md): the
// U-Net's deepest layers, whose weights are 4.5-38 MiB, run up to 1.5x faster with blocks of
// 384 KiB than with one pass over all input channels when the host is quiet, and 2-3x when other
// VMs share its L3; 256 -> 256 channels at 32x104 (2.3 MiB, a 1.7 MiB output tile reloaded at each
// pass) loses up to 20 % when quiet; layers whose weights fit one block are unchanged.
constexpr int64_t kWeightBlockBytes = int64_t{384} << 10;
constexpr int kMinBlockK = 64;    // fewer steps per pass would spend more on the accumulators
constexpr int kMaxBlockK = 8192;  // for few output channels
constexpr int64_t kSlabFloats = int64_t{1} << 18;  // target slab + output tile per task (1 MiB)
constexpr int64_t kMaxSlabFloats = int64_t{1} << 20;  // ... and how far it may grow for a fuller tile

// The lanes of one 16-lane vector that land in one output row: lane l goes to out + offset + l.
struct Piece {
  int64_t offset;
  __mmask16 mask;
};

// The pieces of a micro-tile's kNV vectors: vector v's are pieces[begin[v] .. begin[v + 1]), at
// most 16 / Wp + 2 each (one per output row the vector's lanes fall in).
struct VectorPieces {
  std::vector<Piece> pieces;
  int begin[kNV + 1];
};

// The vector steps shared by the fp32 and the bf16 kernels, overloaded on the element type: fp32
// values (float), bf16 pair units (uint32_t: two bf16 values, the first in the low half) or a
// bf16 slab read as a pair at any element (uint16_t). vmadd(acc, a, b) adds a * b lane by lane in
// fp32, or both products of each lane's pair (vdpbf16ps).
inline __m512 vload(const float* p) { return _mm512_loadu_ps(p); }
inline __m512 vbroadcast(float v) { return _mm512_set1_ps(v); }
inline __m512 vbroadcast_at(const float* p) { return _mm512_set1_ps(*p); }
inline __m512 vmadd(__m512 acc, __m512 a, __m512 b) { return _mm512_fmadd_ps(a, b, acc); }
#if defined(ROADFUSE_BF16)
inline __m512bh vload(const uint32_t* p) { return (__m512bh)_mm512_loadu_si512(p); }
inline __m512bh vbroadcast(uint32_t v) {
  return (__m512bh)_mm512_set1_epi32(static_cast<int>(v));
}
inline __m512bh vbroadcast_at(const uint16_t* p) {
  uint32_t u;
  std::memcpy(&u, p, sizeof u);
  return vbroadcast(u);
}
inline __m512 vmadd(__m512 acc, __m512bh a, __m512bh b) { return _mm512_dpbf16_ps(acc, a, b); }
#endif

// out[i] (+)= A[i] . B over kc reduction steps for kMR channels x kNR pixels, then bias + ReLU
// when `finish`. A is packed [kc][kMR]; B(k) = b + off[k] + 16 v + lane. Unit float: one fp32
// value per step. Unit uint32_t (bf16): each step is a pair of reduction rows, a unit holds the
// pair's two bf16 values (the first in the low half), and vdpbf16ps adds both products in fp32.
template <bool kLoad, typename Unit>
void micro_kernel(int kc, const Unit* a, const Unit* b, const int32_t* off, float* const* out,
                  int rows, const Piece* pieces, const int* begin, const float* bias, bool finish,
                  bool relu) {
  __m512 acc[kMR][kNV];
  for (int i = 0; i < kMR; ++i)
    for (int v = 0; v < kNV; ++v) acc[i][v] = _mm512_setzero_ps();
  if (kLoad)
    for (int i = 0; i < rows; ++i)
      for (int v = 0; v < kNV; ++v)
        for (int p = begin[v]; p < begin[v + 1]; ++p)
          acc[i][v] = _mm512_mask_loadu_ps(acc[i][v], pieces[p].mask, out[i] + pieces[p].offset);
  for (int k = 0; k < kc; ++k) {
    const Unit* bk = b + off[k];
    decltype(vload(bk)) bv[kNV];
#pragma GCC unroll 4
    for (int v = 0; v < kNV; ++v) bv[v] = vload(bk + 16 * v);
#pragma GCC unroll 8
    for (int i = 0; i < kMR; ++i) {
      const auto av = vbroadcast(a[i]);
#pragma GCC unroll 4
      for (int v = 0; v < kNV; ++v) acc[i][v] = vmadd(acc[i][v], av, bv[v]);
    }
    a += kMR;
  }
  if (finish) {
    for (int i = 0; i < rows; ++i)
      for (int v = 0; v < kNV; ++v) {
        if (bias) acc[i][v] = _mm512_add_ps(acc[i][v], _mm512_set1_ps(bias[i]));
        if (relu) acc[i][v] = _mm512_max_ps(acc[i][v], _mm512_setzero_ps());
      }
  }
  for (int i = 0; i < rows; ++i)
    for (int v = 0; v < kNV; ++v)
      for (int p = begin[v]; p < begin[v + 1]; ++p)
        _mm512_mask_storeu_ps(out[i] + pieces[p].offset, pieces[p].mask, acc[i][v]);
}

#if defined(ROADFUSE_BF16)
// bf16 bits of 16 floats, rounded to nearest even (vcvtneps2bf16: a NaN stays a NaN, a denormal
// becomes a zero of its sign), widened to the low half of 16 32-bit lanes.
inline __m512i bf16_low(__m512 v) {
  return _mm512_cvtepu16_epi32((__m256i)_mm512_cvtneps_pbh(v));
}

// dst[i] = the bf16 bits of src[i], i < n.
void to_bf16(const float* src, uint16_t* dst, int64_t n) {
  int64_t i = 0;
  for (; i + 16 <= n; i += 16)
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(dst + i),
                        (__m256i)_mm512_cvtneps_pbh(_mm512_loadu_ps(src + i)));
  if (i < n) {
    const __mmask16 mask = static_cast<__mmask16>((1u << (n - i)) - 1u);
    _mm256_mask_storeu_epi16(dst + i, mask,
                             (__m256i)_mm512_cvtneps_pbh(_mm512_maskz_loadu_ps(mask, src + i)));
  }
}

// The pair unit of two rows: unit[i] = bf16(lo[i]) | bf16(hi[i]) << 16; hi may be nullptr (zeros).
void pair_units(const float* lo, const float* hi, uint32_t* dst, int64_t n) {
  for (int64_t i = 0; i < n; i += 16) {
    const __mmask16 mask =
        n - i >= 16 ? __mmask16{0xffff} : static_cast<__mmask16>((1u << (n - i)) - 1u);
    __m512i u = bf16_low(_mm512_maskz_loadu_ps(mask, lo + i));
    if (hi) u = _mm512_or_si512(u, _mm512_slli_epi32(bf16_low(_mm512_maskz_loadu_ps(mask, hi + i)), 16));
    _mm512_mask_storeu_epi32(dst + i, mask, u);
  }
}
#endif

struct Plan {
  int reach = 0;        // d * (K - 1)
  int Wp = 0;           // slab row width, W + 2p
  int rows = 1;         // output rows per task
  int tiles = 1;        // tasks per image
  int64_t plane = 0;    // slab floats per channel, (rows + reach) * Wp
  int64_t slab = 0;     // slab floats per task, with slack for the last vector's reads
};

// `out_per_row`: floats of output (or output gradient) a task keeps per output row.
Plan make_plan(const ConvGeometry& g, int threads, int64_t out_per_row) {
  Plan p;
  p.reach = g.dilation * (g.K - 1);
  p.Wp = g.W + 2 * g.padding;
  const int64_t per_row = int64_t{g.C} * p.Wp + out_per_row;  // slab + output per row
  auto rows_within = [&](int64_t floats) {
    return static_cast<int>(
        std::clamp<int64_t>(floats / std::max<int64_t>(per_row, 1) - p.reach, 1, g.OH));
  };
  // The share of a task's micro-tile lanes that are real output pixels.
  auto fill = [&](int r) {
    const int64_t end = int64_t{r - 1} * p.Wp + g.OW;
    return static_cast<double>(int64_t{r} * g.OW) / static_cast<double>((end + kNR - 1) / kNR * kNR);
  };
  // Tiles of ceil(OH / t) rows for t tiles per image. Wanted: enough tasks for every thread and a
  // multiple of the thread count (when the rows allow), tiles within kSlabFloats (they stay in
  // cache) and at least 90 % of the micro-tile lanes used. Narrow deep layers cannot have both,
  // so there the fullest tiling up to kMaxSlabFloats wins.
  const int small = rows_within(kSlabFloats), largest = rows_within(kMaxSlabFloats);
  int best_rows = 0;
  double best_fill = -1.0;
  for (int t = (g.OH + largest - 1) / largest; t <= g.OH; ++t) {
    const int r = (g.OH + t - 1) / t;
    const int64_t tasks = int64_t{g.N} * ((g.OH + r - 1) / r);
    if (t < g.OH && (tasks < threads || tasks % threads != 0)) continue;
    if (r <= small && fill(r) >= 0.9) {
      best_rows = r;
      break;
    }
    if (fill(r) > best_fill + 1e-9) {
      best_fill = fill(r);
      best_rows = r;
    }
  }
  p.rows = best_rows;
  p.tiles = (g.OH + p.rows - 1) / p.rows;
  p.plane = int64_t{p.rows + p.reach} * p.Wp;
  p.slab = int64_t{g.C} * p.plane + kNR + p.reach + 16;
  return p;
}

// The slab offset of each reduction step k = (c, kh, kw): c * plane + kh*d * Wp + kw*d.
std::vector<int32_t> slab_offsets(const ConvGeometry& g, const Plan& plan) {
  std::vector<int32_t> off(static_cast<std::size_t>(g.C) * g.K * g.K);
  for (int c = 0; c < g.C; ++c)
    for (int kh = 0; kh < g.K; ++kh)
      for (int kw = 0; kw < g.K; ++kw)
        off[(c * g.K + kh) * g.K + kw] = static_cast<int32_t>(
            c * plan.plane + int64_t{kh} * g.dilation * plan.Wp + int64_t{kw} * g.dilation);
  return off;
}

// Rows [oh0 - p, oh0 - p + rows + reach) of planes [c0, c1) of one image's slab, zero outside the
// image, each padded by p zeros on both sides to Wp; the trailing slack with the last plane.
// Unit float: a plane per channel. Unit uint32_t (bf16): a plane per channel pair, of the pair
// units of channels 2c and 2c + 1 (nn/precision.h), a missing odd last channel zero.
template <typename Unit>
void fill_slab(const float* image, Unit* slab, const ConvGeometry& g, const Plan& plan, int oh0,
               int task_rows, int c0, int c1) {
  constexpr bool kBf16 = !std::is_same_v<Unit, float>;
  const int planes = kBf16 ? (g.C + 1) / 2 : g.C;
  const int64_t channel = int64_t{g.H} * g.W;
  const int slab_rows = task_rows + plan.reach;
  const int pad = g.padding;
  for (int c = c0; c < c1; ++c) {
    Unit* dst_plane = slab + c * plan.plane;
    for (int j = 0; j < slab_rows; ++j) {
      Unit* dst = dst_plane + int64_t{j} * plan.Wp;
      const int ih = oh0 - pad + j;
      if (ih < 0 || ih >= g.H) {
        std::memset(dst, 0, sizeof(Unit) * static_cast<std::size_t>(plan.Wp));
        continue;
      }
      std::memset(dst, 0, sizeof(Unit) * static_cast<std::size_t>(pad));
      const int64_t row = int64_t{ih} * g.W;
      if constexpr (kBf16) {
#if defined(ROADFUSE_BF16)
        const float* lo = image + 2 * c * channel + row;
        pair_units(lo, 2 * c + 1 < g.C ? lo + channel : nullptr, dst + pad, g.W);
#endif
      } else {
        std::memcpy(dst + pad, image + c * channel + row, sizeof(float) * static_cast<std::size_t>(g.W));
      }
      std::memset(dst + pad + g.W, 0, sizeof(Unit) * static_cast<std::size_t>(pad));
    }
    // Rows of a short last tile: zero, so reads past the task's rows stay finite.
    const int64_t used = int64_t{slab_rows} * plan.Wp;
    std::memset(dst_plane + used, 0, sizeof(Unit) * static_cast<std::size_t>(plan.plane - used));
  }
  if (c1 == planes)
    std::memset(slab + planes * plan.plane, 0,
                sizeof(Unit) * static_cast<std::size_t>(plan.slab - planes * plan.plane));
}

// The output addresses of the micro-tile starting at slab pixel q0 of a task whose first output
// row is oh0: pixel q = r * Wp + col is stored at (oh0 + r) * OW + col when col < OW and q < end.
void segment_pieces(int64_t q0, int64_t end, int oh0, const ConvGeometry& g, const Plan& plan,
                    VectorPieces& out) {
  out.pieces.clear();
  for (int v = 0; v < kNV; ++v) {
    out.begin[v] = static_cast<int>(out.pieces.size());
    const int64_t qs = q0 + 16 * v;
    for (int64_t r = qs / plan.Wp; r * plan.Wp < std::min(qs + 16, end); ++r) {
      const int64_t lo = std::max<int64_t>(0, r * plan.Wp - qs);
      const int64_t hi = std::min<int64_t>({16, r * plan.Wp + g.OW - qs, end - qs});
      if (hi <= lo) continue;
      const unsigned bits = ((1u << hi) - 1u) & ~((1u << lo) - 1u);
      out.pieces.push_back({(oh0 + r) * g.OW + qs - r * plan.Wp, static_cast<__mmask16>(bits)});
    }
  }
  out.begin[kNV] = static_cast<int>(out.pieces.size());
}

// y (+)= conv2d(x, w) (+ b, ReLU) for a stride-1 geometry. With `flipped`, w is the weight
// [C, O, K, K] of the conv whose input gradient this is, read as conv_weight[o][c][k] =
// w[c][o][K*K - 1 - k] (input_grad_as_conv without the copy).
// Unit float: fp32. Unit uint32_t: bf16 operands (nn/precision.h), the reduction taken over pairs
// of input channels, so the slab and the packed weight hold one pair unit per (channel pair, ...).
template <typename Unit>
void conv2d_direct(const float* x, const float* w, const float* b, float* y, const ConvGeometry& g,
                   bool accumulate, bool relu, bool flipped = false) {
  constexpr bool kBf16 = !std::is_same_v<Unit, float>;
  if (g.N == 0 || g.O == 0 || g.OH <= 0 || g.OW <= 0) return;
  const int KK = g.K * g.K;
  const int64_t work = int64_t{g.N} * g.O * g.C * KK * g.OH * g.OW;
  // The slab's geometry: one plane per input channel, or per channel pair in bf16.
  ConvGeometry gs = g;
  if (kBf16) gs.C = (g.C + 1) / 2;
  const int64_t col_rows = int64_t{gs.C} * KK;  // reduction steps
  const int max_threads = threads_for(work, kParallelConvWork);
  const Plan plan = make_plan(gs, max_threads, int64_t{g.O} * g.OW);
  const int tasks = g.N * plan.tiles;
  const int threads = std::max(1, std::min(max_threads, tasks));

  // The weight in panels of kMR output channels: panel[k][i] = w[o0 + i][k], zero past O.
  auto weight = [&](int o, int c, int k) {
    return flipped ? w[(int64_t{c} * g.O + o) * KK + KK - 1 - k] : w[(int64_t{o} * g.C + c) * KK + k];
  };
  const int panels = (g.O + kMR - 1) / kMR;
  Buffer packed_buffer(static_cast<std::size_t>(panels * col_rows * kMR));
  Unit* packed = reinterpret_cast<Unit*>(packed_buffer.data());
  const int pack_threads = std::max(1, std::min(threads, panels));
#pragma omp parallel for schedule(static) num_threads(pack_threads) if (pack_threads > 1)
  for (int p = 0; p < panels; ++p) {
    Unit* dst = packed + p * col_rows * kMR;
    for (int i = 0; i < kMR; ++i) {
      const int o = p * kMR + i;
      if (o >= g.O) {
        for (int64_t k = 0; k < col_rows; ++k) dst[k * kMR + i] = Unit{0};
      } else if constexpr (kBf16) {
        for (int cp = 0; cp < gs.C; ++cp)
          for (int k = 0; k < KK; ++k) {
            const float lo = weight(o, 2 * cp, k);
            const float hi = 2 * cp + 1 < g.C ? weight(o, 2 * cp + 1, k) : 0.0f;
            dst[(int64_t{cp} * KK + k) * kMR + i] =
                uint32_t{bf16_bits(lo)} | uint32_t{bf16_bits(hi)} << 16;
          }
      } else if (!flipped) {
        for (int64_t k = 0; k < col_rows; ++k) dst[k * kMR + i] = w[o * col_rows + k];
      } else {
        for (int c = 0; c < g.C; ++c)
          for (int k = 0; k < KK; ++k) dst[(int64_t{c} * KK + k) * kMR + i] = weight(o, c, k);
      }
    }
  }
  const std::vector<int32_t> off = slab_offsets(gs, plan);

  const int64_t out_pixels = int64_t{g.OH} * g.OW;
  const int64_t in_size = int64_t{g.C} * g.H * g.W;
  const int64_t out_size = int64_t{g.O} * out_pixels;
  // Passes of at most max_k steps, as even as they go.
  const int64_t max_k = std::clamp<int64_t>(
      kWeightBlockBytes / (int64_t{panels} * kMR * static_cast<int64_t>(sizeof(Unit))), kMinBlockK,
      kMaxBlockK);
  const int blocks = static_cast<int>((col_rows + max_k - 1) / max_k);
  const int block_k = static_cast<int>((col_rows + blocks - 1) / blocks);
  Buffer slabs(static_cast<std::size_t>(plan.slab * threads));
#pragma omp parallel num_threads(threads) if (threads > 1)
  {
    Unit* slab = reinterpret_cast<Unit*>(slabs.data()) + omp_get_thread_num() * plan.slab;
    VectorPieces pieces;
    pieces.pieces.reserve(64);
    float* out_rows[kMR];
    // Tasks are handed out as threads come free, so a thread on a busy core takes fewer of them.
    // A task's outputs are computed the same on any thread: the bits do not change.
#pragma omp for schedule(dynamic)
    for (int task = 0; task < tasks; ++task) {
      const int n = task / plan.tiles;
      const int oh0 = (task % plan.tiles) * plan.rows;
      const int task_rows = std::min(g.OH, oh0 + plan.rows) - oh0;
      fill_slab(x + n * in_size, slab, g, plan, oh0, task_rows, 0, gs.C);
      const int64_t end = int64_t{task_rows - 1} * plan.Wp + g.OW;
      float* out_image = y + n * out_size;
      for (int blk = 0; blk < blocks; ++blk) {
        const int64_t k0 = int64_t{blk} * block_k;
        const int kc = static_cast<int>(std::min<int64_t>(block_k, col_rows - k0));
        const bool first = blk == 0, finish = blk == blocks - 1;
        for (int64_t q0 = 0; q0 < end; q0 += kNR) {
          segment_pieces(q0, end, oh0, g, plan, pieces);
          for (int p = 0; p < panels; ++p) {
            const int rows = std::min(kMR, g.O - p * kMR);
            for (int i = 0; i < rows; ++i) out_rows[i] = out_image + (p * kMR + i) * out_pixels;
            const Unit* a = packed + (p * col_rows + k0) * kMR;
            const float* bias = finish && b ? b + p * kMR : nullptr;
            if (first && !accumulate)
              micro_kernel<false>(kc, a, slab + q0, off.data() + k0, out_rows, rows,
                                  pieces.pieces.data(), pieces.begin, bias, finish, relu);
            else
              micro_kernel<true>(kc, a, slab + q0, off.data() + k0, out_rows, rows,
                                 pieces.pieces.data(), pieces.begin, bias, finish, relu);
          }
        }
      }
    }
  }
}

// --- weight gradient ---
//
// dw[o][k] = sum over pixels q of dy[o][q] * slab[off[k] + q]. Lanes run over output channels:
// dy is transposed per task into dyT[q][o] (o padded to the panel width), and the micro-kernel
// broadcasts one slab value per k and step q against 16*NV channels of dyT[q], accumulating
// dwT[k][o] in registers over the task's whole pixel range. Threads split the reduction rows k
// of each task, so every dwT entry is summed by one thread over the tasks in order: the result
// does not depend on the thread count.

// In-register transpose of a 16x16 block: r[j][i] = r_in[i][j].
inline void transpose16(__m512 r[16]) {
  __m512 t[16];
  for (int i = 0; i < 8; ++i) {
    t[2 * i] = _mm512_unpacklo_ps(r[2 * i], r[2 * i + 1]);
    t[2 * i + 1] = _mm512_unpackhi_ps(r[2 * i], r[2 * i + 1]);
  }
  for (int i = 0; i < 4; ++i) {
    r[4 * i + 0] = _mm512_shuffle_ps(t[4 * i + 0], t[4 * i + 2], _MM_SHUFFLE(1, 0, 1, 0));
    r[4 * i + 1] = _mm512_shuffle_ps(t[4 * i + 0], t[4 * i + 2], _MM_SHUFFLE(3, 2, 3, 2));
    r[4 * i + 2] = _mm512_shuffle_ps(t[4 * i + 1], t[4 * i + 3], _MM_SHUFFLE(1, 0, 1, 0));
    r[4 * i + 3] = _mm512_shuffle_ps(t[4 * i + 1], t[4 * i + 3], _MM_SHUFFLE(3, 2, 3, 2));
  }
  for (int i = 0; i < 4; ++i) {
    t[i] = _mm512_shuffle_f32x4(r[i], r[4 + i], 0x88);
    t[4 + i] = _mm512_shuffle_f32x4(r[i], r[4 + i], 0xdd);
    t[8 + i] = _mm512_shuffle_f32x4(r[8 + i], r[12 + i], 0x88);
    t[12 + i] = _mm512_shuffle_f32x4(r[8 + i], r[12 + i], 0xdd);
  }
  for (int i = 0; i < 4; ++i) {
    r[i] = _mm512_shuffle_f32x4(t[i], t[8 + i], 0x88);
    r[8 + i] = _mm512_shuffle_f32x4(t[i], t[8 + i], 0xdd);
    r[4 + i] = _mm512_shuffle_f32x4(t[4 + i], t[12 + i], 0x88);
    r[12 + i] = _mm512_shuffle_f32x4(t[4 + i], t[12 + i], 0xdd);
  }
}

// dyT[(r * Wp + col) * ld + o] = dy[o][oh0 + r][col] for col < OW, 0 for the pad columns and for
// o >= O; channel blocks [b0, b1) of 16.
void fill_grad_transposed(const float* dy_image, float* dyT, int64_t ld, const ConvGeometry& g,
                          const Plan& plan, int oh0, int task_rows, int b0, int b1) {
  const int64_t out_pixels = int64_t{g.OH} * g.OW;
  __m512 r[16];
  for (int blk = b0; blk < b1; ++blk)
    for (int row = 0; row < task_rows; ++row)
      for (int col0 = 0; col0 < plan.Wp; col0 += 16) {
        const int valid = std::clamp(g.OW - col0, 0, 16);
        const __mmask16 mask = static_cast<__mmask16>((1u << valid) - 1u);
        for (int i = 0; i < 16; ++i) {
          const int o = blk * 16 + i;
          r[i] = o < g.O && valid > 0
                     ? _mm512_maskz_loadu_ps(mask, dy_image + o * out_pixels +
                                                       int64_t{oh0 + row} * g.OW + col0)
                     : _mm512_setzero_ps();
        }
        transpose16(r);
        float* dst = dyT + (int64_t{row} * plan.Wp + col0) * ld + blk * 16;
        const int rows_out = std::min(16, plan.Wp - col0);
        for (int j = 0; j < rows_out; ++j) _mm512_storeu_ps(dst + j * ld, r[j]);
      }
}

// dwT[kh*3 + kw][lanes] += sum_q row0[kh*Wp + kw + q] * dyT[q][lanes] for one channel of a 3x3,
// dilation-1 conv: the nine slab reads are three row pointers with constant displacements.
// S float: fp32, `steps` pixels. S uint16_t (bf16): the pixels in pairs, `steps` pairs: dyT[qp]
// holds the pair units of pixels 2qp and 2qp + 1 and row0 is the channel's plane of the bf16 slab,
// so one vdpbf16ps adds both pixels' products for 16 output channels.
template <int NV, typename S, typename D>
void grad_kernel_3x3(int64_t steps, const S* row0, int64_t Wp, const D* dyT, int64_t ld,
                     float* dwT, int64_t ldw) {
  constexpr int kPixels = std::is_same_v<S, float> ? 1 : 2;  // per step
  __m512 acc[9][NV];
  for (int j = 0; j < 9; ++j)
    for (int v = 0; v < NV; ++v) acc[j][v] = _mm512_loadu_ps(dwT + j * ldw + 16 * v);
  for (int64_t q = 0; q < steps; ++q) {
    decltype(vload(dyT)) d[NV];
    for (int v = 0; v < NV; ++v) d[v] = vload(dyT + q * ld + 16 * v);
    const int64_t x = kPixels * q;
    const S* rows[3] = {row0 + x, row0 + Wp + x, row0 + 2 * Wp + x};
#pragma GCC unroll 3
    for (int kh = 0; kh < 3; ++kh)
#pragma GCC unroll 3
      for (int kw = 0; kw < 3; ++kw) {
        const auto s = vbroadcast_at(rows[kh] + kw);
        for (int v = 0; v < NV; ++v) acc[kh * 3 + kw][v] = vmadd(acc[kh * 3 + kw][v], s, d[v]);
      }
  }
  for (int j = 0; j < 9; ++j)
    for (int v = 0; v < NV; ++v) _mm512_storeu_ps(dwT + j * ldw + 16 * v, acc[j][v]);
}

// The same for up to 8 arbitrary reduction rows k (slab offsets off[0..count)).
template <int NV, typename S, typename D>
void grad_kernel_generic(int64_t steps, const S* slab, const int32_t* off, int count,
                         const D* dyT, int64_t ld, float* dwT, int64_t ldw) {
  constexpr int kPixels = std::is_same_v<S, float> ? 1 : 2;
  constexpr int kRows = 8;
  __m512 acc[kRows][NV];
  const S* src[kRows];
  for (int j = 0; j < kRows; ++j) {
    src[j] = slab + off[std::min(j, count - 1)];
    for (int v = 0; v < NV; ++v)
      acc[j][v] = j < count ? _mm512_loadu_ps(dwT + j * ldw + 16 * v) : _mm512_setzero_ps();
  }
  for (int64_t q = 0; q < steps; ++q) {
    decltype(vload(dyT)) d[NV];
    for (int v = 0; v < NV; ++v) d[v] = vload(dyT + q * ld + 16 * v);
    for (int j = 0; j < kRows; ++j) {
      const auto s = vbroadcast_at(src[j] + kPixels * q);
      for (int v = 0; v < NV; ++v) acc[j][v] = vmadd(acc[j][v], s, d[v]);
    }
  }
  for (int j = 0; j < count; ++j)
    for (int v = 0; v < NV; ++v) _mm512_storeu_ps(dwT + j * ldw + 16 * v, acc[j][v]);
}

template <int NV, bool kBf16>
void weight_grad_direct(const float* x, const float* dy, float* dw, const ConvGeometry& g) {
  constexpr int kPanel = 16 * NV;
  const int KK = g.K * g.K;
  const int64_t col_rows = int64_t{g.C} * KK;
  const int64_t out_pixels = int64_t{g.OH} * g.OW;
  const int64_t in_size = int64_t{g.C} * g.H * g.W;
  const int64_t out_size = int64_t{g.O} * out_pixels;
  const int64_t ld = (g.O + kPanel - 1) / kPanel * kPanel;
  const int panels = static_cast<int>(ld / kPanel);
  const int blocks16 = static_cast<int>(ld / 16);
  const int64_t work = int64_t{g.N} * g.O * col_rows * g.OH * g.OW;
  const int threads = threads_for(work, kParallelConvWork);
  // Threads share each task, so the plan needs no task count per thread.
  const Plan plan = make_plan(g, 1, int64_t{ld} * (g.W + 2 * g.padding));
  const int tasks = g.N * plan.tiles;
  const bool by_rows3 = g.K == 3 && g.dilation == 1;
  // Units of reduction rows the threads split: channels (3x3) or groups of 8 rows.
  const int units = by_rows3 ? g.C : static_cast<int>((col_rows + 7) / 8);
  const std::vector<int32_t> off = slab_offsets(g, plan);
  Buffer slab(static_cast<std::size_t>(plan.slab));
  Buffer dyT(static_cast<std::size_t>(int64_t{plan.rows} * plan.Wp * ld));
  Buffer dwT(static_cast<std::size_t>(col_rows * ld));
  std::memset(dwT.data(), 0, sizeof(float) * static_cast<std::size_t>(col_rows * ld));
  // bf16: the slab once more in bf16 (one spare element, zero: a pair read may start at the
  // last one), and dyT as pair units of two pixels. From the buffer pool, as the fp32 buffers.
  Buffer slab16_buffer(kBf16 ? static_cast<std::size_t>(plan.slab / 2 + 1) : 0);
  Buffer dyT2_buffer(
      kBf16 ? static_cast<std::size_t>((int64_t{plan.rows} * plan.Wp + 1) / 2 * ld) : 0);
  uint16_t* slab16 = reinterpret_cast<uint16_t*>(slab16_buffer.data());
  uint32_t* dyT2 = reinterpret_cast<uint32_t*>(dyT2_buffer.data());
  if (kBf16) slab16[plan.slab] = 0;
  // Every step below is split into independent pieces that threads take as they come free
  // (channels, channel blocks, reduction rows), so a thread on a busy core does less of it. Each
  // dwT entry is summed by whichever thread owns its rows, over the tasks in order and the pixels
  // in order: the bits depend on neither the thread count nor the schedule.
#pragma omp parallel num_threads(threads) if (threads > 1)
  {
    for (int task = 0; task < tasks; ++task) {
      const int n = task / plan.tiles;
      const int oh0 = (task % plan.tiles) * plan.rows;
      const int task_rows = std::min(g.OH, oh0 + plan.rows) - oh0;
      const int64_t Q = int64_t{task_rows} * plan.Wp;
      const int64_t QP = (Q + 1) / 2;
#pragma omp for schedule(dynamic) nowait
      for (int c = 0; c < g.C; ++c) {
        fill_slab(x + n * in_size, slab.data(), g, plan, oh0, task_rows, c, c + 1);
        if constexpr (kBf16) {
#if defined(ROADFUSE_BF16)
          // The channel in bf16; the last one also takes the slab's slack.
          const int64_t s0 = int64_t{c} * plan.plane;
          const int64_t s1 = c + 1 == g.C ? plan.slab : s0 + plan.plane;
          to_bf16(slab.data() + s0, slab16 + s0, s1 - s0);
#endif
        }
      }
#pragma omp for schedule(dynamic)
      for (int blk = 0; blk < blocks16; ++blk) {
        fill_grad_transposed(dy + n * out_size, dyT.data(), ld, g, plan, oh0, task_rows, blk,
                             blk + 1);
        if constexpr (kBf16) {
#if defined(ROADFUSE_BF16)
          // The block's pixel pairs; an odd last pixel pairs with zeros.
          for (int64_t qp = 0; qp < QP; ++qp) {
            const float* lo = dyT.data() + 2 * qp * ld + blk * 16;
            pair_units(lo, 2 * qp + 1 < Q ? lo + ld : nullptr, dyT2 + qp * ld + blk * 16, 16);
          }
#endif
        }
      }
      // The kernels over one unit of reduction rows: on the fp32 slab and dyT, pixel by pixel, or
      // on the bf16 ones, pixel pair by pixel pair.
      auto accumulate = [&](int u, const auto* slab_data, const auto* dyt, int64_t steps) {
        for (int p = 0; p < panels; ++p) {
          if (by_rows3) {
            grad_kernel_3x3<NV>(steps, slab_data + u * plan.plane, plan.Wp, dyt + p * kPanel, ld,
                                dwT.data() + int64_t{u} * 9 * ld + p * kPanel, ld);
          } else {
            const int64_t k0 = int64_t{u} * 8;
            const int count = static_cast<int>(std::min<int64_t>(8, col_rows - k0));
            grad_kernel_generic<NV>(steps, slab_data, off.data() + k0, count, dyt + p * kPanel,
                                    ld, dwT.data() + k0 * ld + p * kPanel, ld);
          }
        }
      };
      // The barrier at its end keeps the next task's fill from overwriting what a kernel reads.
#pragma omp for schedule(dynamic)
      for (int u = 0; u < units; ++u) {
        if constexpr (kBf16) {
#if defined(ROADFUSE_BF16)
          accumulate(u, slab16, dyT2, QP);
#endif
        } else {
          accumulate(u, slab.data(), dyT.data(), Q);
        }
      }
    }
  }
  // dw[o][k] += dwT[k][o], in 16x16 blocks.
  const int64_t k_blocks = (col_rows + 15) / 16;
  const int out_threads = static_cast<int>(std::max<int64_t>(1, std::min<int64_t>(threads, k_blocks)));
#pragma omp parallel for schedule(static) num_threads(out_threads) if (out_threads > 1)
  for (int64_t kb = 0; kb < k_blocks; ++kb) {
    const int64_t k0 = kb * 16;
    const int kn = static_cast<int>(std::min<int64_t>(16, col_rows - k0));
    const __mmask16 kmask = static_cast<__mmask16>((1u << kn) - 1u);
    __m512 r[16];
    for (int ob = 0; ob < blocks16; ++ob) {
      for (int j = 0; j < 16; ++j)
        r[j] = j < kn ? _mm512_loadu_ps(dwT.data() + (k0 + j) * ld + ob * 16) : _mm512_setzero_ps();
      transpose16(r);  // r[i] = dwT[k0 .. k0 + 16][o = ob * 16 + i]
      for (int i = 0; i < 16 && ob * 16 + i < g.O; ++i) {
        float* dst = dw + (int64_t{ob} * 16 + i) * col_rows + k0;
        _mm512_mask_storeu_ps(dst, kmask, _mm512_add_ps(_mm512_maskz_loadu_ps(kmask, dst), r[i]));
      }
    }
  }
}

}  // namespace

bool conv2d_direct_supported(const ConvGeometry& g) {
  // Slab offsets are 32-bit: a whole image's slab must stay below 2^31 floats.
  const int64_t slab = int64_t{g.C} * (g.OH + g.dilation * (g.K - 1)) * (g.W + 2 * g.padding);
  return g.stride == 1 && g.C > 0 && slab < (int64_t{1} << 31);
}

void conv2d_forward_direct(const float* x, const float* w, const float* b, float* y,
                           const ConvGeometry& g) {
  conv2d_direct<float>(x, w, b, y, g, /*accumulate=*/false, /*relu=*/false);
}

void conv2d_relu_forward_direct(const float* x, const float* w, const float* b, float* y,
                                const ConvGeometry& g) {
  conv2d_direct<float>(x, w, b, y, g, /*accumulate=*/false, /*relu=*/true);
}

namespace {

template <typename Unit>
void conv2d_backward_direct_as(const float* x, const float* w, const float* dy, float* dx,
                               float* dw, float* db, const ConvGeometry& g) {
  constexpr bool kBf16 = !std::is_same_v<Unit, float>;
  if (db) add_bias_grad(dy, db, g.N, g.O, int64_t{g.OH} * g.OW);
  // With few reduction rows (a first layer's 1-4 input channels) the tiled GEMM measured faster.
  if (dw && int64_t{g.C} * g.K * g.K < 64)
    conv2d_backward_tiled(x, w, dy, nullptr, dw, nullptr, g);
  else if (dw && g.O <= 16)
    weight_grad_direct<1, kBf16>(x, dy, dw, g);
  else if (dw)
    weight_grad_direct<2, kBf16>(x, dy, dw, g);
  if (!dx) return;
  if (g.padding > g.dilation * (g.K - 1)) {  // the input gradient is no stride-1 conv
    conv2d_backward_tiled(x, w, dy, dx, nullptr, nullptr, g);
    return;
  }
  const ConvGeometry t = input_grad_geometry(g);  // dx = conv(dy, w flipped, transposed)
  conv2d_direct<Unit>(dy, w, nullptr, dx, t, /*accumulate=*/true, /*relu=*/false, /*flipped=*/true);
}

}  // namespace

void conv2d_backward_direct(const float* x, const float* w, const float* dy, float* dx, float* dw,
                            float* db, const ConvGeometry& g) {
  conv2d_backward_direct_as<float>(x, w, dy, dx, dw, db, g);
}

#if defined(ROADFUSE_BF16)

void conv2d_forward_direct_bf16(const float* x, const float* w, const float* b, float* y,
                                const ConvGeometry& g) {
  conv2d_direct<uint32_t>(x, w, b, y, g, /*accumulate=*/false, /*relu=*/false);
}

void conv2d_relu_forward_direct_bf16(const float* x, const float* w, const float* b, float* y,
                                     const ConvGeometry& g) {
  conv2d_direct<uint32_t>(x, w, b, y, g, /*accumulate=*/false, /*relu=*/true);
}

void conv2d_backward_direct_bf16(const float* x, const float* w, const float* dy, float* dx,
                                 float* dw, float* db, const ConvGeometry& g) {
  conv2d_backward_direct_as<uint32_t>(x, w, dy, dx, dw, db, g);
}

void round_to_bf16(const float* src, float* dst, int64_t n) {
  std::vector<uint16_t> bits(static_cast<std::size_t>(n));
  to_bf16(src, bits.data(), n);
  for (int64_t i = 0; i < n; ++i) {
    const uint32_t u = uint32_t{bits[i]} << 16;
    std::memcpy(dst + i, &u, sizeof u);
  }
}

#endif

#else  // no AVX-512: the tiled kernels serve every geometry

bool conv2d_direct_supported(const ConvGeometry&) { return false; }

void conv2d_forward_direct(const float* x, const float* w, const float* b, float* y,
                           const ConvGeometry& g) {
  conv2d_forward_tiled(x, w, b, y, g);
}

void conv2d_relu_forward_direct(const float* x, const float* w, const float* b, float* y,
                                const ConvGeometry& g) {
  conv2d_relu_forward_tiled(x, w, b, y, g);
}

void conv2d_backward_direct(const float* x, const float* w, const float* dy, float* dx, float* dw,
                            float* db, const ConvGeometry& g) {
  conv2d_backward_tiled(x, w, dy, dx, dw, db, g);
}

#endif

#if !defined(ROADFUSE_BF16)
namespace {
[[noreturn]] void no_bf16() {
  throw std::logic_error("bf16 conv kernels called in a build without them (nn/precision.h)");
}
}  // namespace
void conv2d_forward_direct_bf16(const float*, const float*, const float*, float*,
                                const ConvGeometry&) { no_bf16(); }
void conv2d_relu_forward_direct_bf16(const float*, const float*, const float*, float*,
                                     const ConvGeometry&) { no_bf16(); }
void conv2d_backward_direct_bf16(const float*, const float*, const float*, float*, float*, float*,
                                 const ConvGeometry&) { no_bf16(); }
void round_to_bf16(const float*, float*, int64_t) { no_bf16(); }
#endif

}  // namespace roadfuse::nn
