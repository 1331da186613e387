// Direct AVX-512 convolution for stride-1 conv2d: see nn/conv_direct.h for the idea. Tested
// against the reference kernels in tests/test_nn_fast_kernels.cpp.
#include "nn/conv_direct.h"

#include <omp.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <vector>

#include "nn/conv_fast.h"
#include "nn/tensor.h"
#include "nn/threads.h"

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

namespace roadfuse::nn {

#if defined(__AVX512F__)

namespace {

constexpr int kMR = 8;            // output channels per micro-tile
constexpr int kNV = 3;            // 16-lane vectors per micro-tile row
constexpr int kNR = 16 * kNV;     // output pixels per micro-tile
constexpr int kBlockK = 256;      // reduction depth per pass (about kBlockK / (K*K) channels)
constexpr int64_t kSlabFloats = int64_t{1} << 18;  // target slab + output tile per task (1 MiB)
constexpr int64_t kParallelWork = int64_t{1} << 20;  // multiply-adds below which one thread runs

// The lanes of one 16-lane vector that land in one output row: lane l goes to out + offset + l.
struct Piece {
  int64_t offset;
  __mmask16 mask;
};

// Up to this many pieces per vector (a vector spans 16 / Wp + 2 rows at most).
struct VectorPieces {
  std::vector<Piece> pieces;
  int begin[kNV + 1];
};

// out[i] (+)= A[i] . B over kc reduction steps for kMR channels x kNR pixels, then bias + ReLU
// when `finish`. A is packed [kc][kMR]; B(k) = b + off[k] + 16 v + lane.
template <bool kLoad>
void micro_kernel(int kc, const float* a, const float* b, const int32_t* off, float* const* out,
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
    const float* bk = b + off[k];
    __m512 bv[kNV];
#pragma GCC unroll 4
    for (int v = 0; v < kNV; ++v) bv[v] = _mm512_loadu_ps(bk + 16 * v);
#pragma GCC unroll 8
    for (int i = 0; i < kMR; ++i) {
      const __m512 av = _mm512_set1_ps(a[i]);
#pragma GCC unroll 4
      for (int v = 0; v < kNV; ++v) acc[i][v] = _mm512_fmadd_ps(av, bv[v], acc[i][v]);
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

struct Plan {
  int reach = 0;        // d * (K - 1)
  int Wp = 0;           // slab row width, W + 2p
  int rows = 1;         // output rows per task
  int tiles = 1;        // tasks per image
  int64_t plane = 0;    // slab floats per channel, (rows + reach) * Wp
  int64_t slab = 0;     // slab floats per task, with slack for the last vector's reads
  int block_channels = 1;
};

Plan make_plan(const ConvGeometry& g, int threads) {
  Plan p;
  p.reach = g.dilation * (g.K - 1);
  p.Wp = g.W + 2 * g.padding;
  const int64_t per_row = int64_t{g.C} * p.Wp + int64_t{g.O} * g.OW;  // slab + output per row
  int rows = static_cast<int>(std::clamp<int64_t>(kSlabFloats / std::max<int64_t>(per_row, 1) -
                                                      p.reach, 1, g.OH));
  int tiles = (g.OH + rows - 1) / rows;
  // Enough tasks for every thread, and a multiple of the thread count when the rows allow.
  while (tiles < g.OH && (int64_t{g.N} * tiles < threads || (int64_t{g.N} * tiles) % threads != 0))
    ++tiles;
  p.rows = (g.OH + tiles - 1) / tiles;
  p.tiles = (g.OH + p.rows - 1) / p.rows;
  p.plane = int64_t{p.rows + p.reach} * p.Wp;
  p.slab = int64_t{g.C} * p.plane + kNR + p.reach + 16;
  p.block_channels = std::max(1, kBlockK / (g.K * g.K));
  return p;
}

// Rows [oh0 - p, oh0 - p + rows + reach) of every channel of one image, zero outside the image,
// each padded by p zeros on both sides to Wp.
void fill_slab(const float* image, float* slab, const ConvGeometry& g, const Plan& plan, int oh0,
               int task_rows) {
  const int slab_rows = task_rows + plan.reach;
  const int pad = g.padding;
  for (int c = 0; c < g.C; ++c) {
    const float* plane = image + int64_t{c} * g.H * g.W;
    float* dst_plane = slab + c * plan.plane;
    for (int j = 0; j < slab_rows; ++j) {
      float* dst = dst_plane + int64_t{j} * plan.Wp;
      const int ih = oh0 - pad + j;
      if (ih < 0 || ih >= g.H) {
        std::memset(dst, 0, sizeof(float) * static_cast<std::size_t>(plan.Wp));
        continue;
      }
      std::memset(dst, 0, sizeof(float) * static_cast<std::size_t>(pad));
      std::memcpy(dst + pad, plane + int64_t{ih} * g.W, sizeof(float) * static_cast<std::size_t>(g.W));
      std::memset(dst + pad + g.W, 0, sizeof(float) * static_cast<std::size_t>(pad));
    }
    // Rows of a short last tile: zero, so reads past the task's rows stay finite.
    const int64_t used = int64_t{slab_rows} * plan.Wp;
    std::memset(dst_plane + used, 0, sizeof(float) * static_cast<std::size_t>(plan.plane - used));
  }
  std::memset(slab + g.C * plan.plane, 0,
              sizeof(float) * static_cast<std::size_t>(plan.slab - g.C * plan.plane));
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

// y (+)= conv2d(x, w) (+ b, ReLU) for a stride-1 geometry.
void conv2d_direct(const float* x, const float* w, const float* b, float* y, const ConvGeometry& g,
                   bool accumulate, bool relu) {
  if (g.N == 0 || g.O == 0 || g.OH <= 0 || g.OW <= 0) return;
  const int KK = g.K * g.K;
  const int64_t col_rows = int64_t{g.C} * KK;
  const int64_t work = int64_t{g.N} * g.O * col_rows * g.OH * g.OW;
  const int max_threads = work < kParallelWork ? 1 : num_threads();
  const Plan plan = make_plan(g, max_threads);
  const int tasks = g.N * plan.tiles;
  const int threads = std::max(1, std::min(max_threads, tasks));

  // The weight in panels of kMR output channels: panel[k][i] = w[o0 + i][k], zero past O.
  const int panels = (g.O + kMR - 1) / kMR;
  Buffer packed(static_cast<std::size_t>(panels * col_rows * kMR));
  for (int p = 0; p < panels; ++p) {
    float* dst = packed.data() + p * col_rows * kMR;
    for (int64_t k = 0; k < col_rows; ++k)
      for (int i = 0; i < kMR; ++i) {
        const int o = p * kMR + i;
        dst[k * kMR + i] = o < g.O ? w[o * col_rows + k] : 0.0f;
      }
  }
  // Slab offset of each reduction step k = (c, kh, kw).
  std::vector<int32_t> off(static_cast<std::size_t>(col_rows));
  for (int c = 0; c < g.C; ++c)
    for (int kh = 0; kh < g.K; ++kh)
      for (int kw = 0; kw < g.K; ++kw)
        off[(c * g.K + kh) * g.K + kw] = static_cast<int32_t>(
            c * plan.plane + int64_t{kh} * g.dilation * plan.Wp + int64_t{kw} * g.dilation);

  const int64_t out_pixels = int64_t{g.OH} * g.OW;
  const int64_t in_size = int64_t{g.C} * g.H * g.W;
  const int64_t out_size = int64_t{g.O} * out_pixels;
  const int block_k = plan.block_channels * KK;
  const int blocks = static_cast<int>((col_rows + block_k - 1) / block_k);
  Buffer slabs(static_cast<std::size_t>(plan.slab * threads));
#pragma omp parallel num_threads(threads) if (threads > 1)
  {
    float* slab = slabs.data() + omp_get_thread_num() * plan.slab;
    VectorPieces pieces;
    pieces.pieces.reserve(64);
    float* out_rows[kMR];
#pragma omp for schedule(static)
    for (int task = 0; task < tasks; ++task) {
      const int n = task / plan.tiles;
      const int oh0 = (task % plan.tiles) * plan.rows;
      const int task_rows = std::min(g.OH, oh0 + plan.rows) - oh0;
      fill_slab(x + n * in_size, slab, g, plan, oh0, task_rows);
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
            const float* a = packed.data() + (p * col_rows + k0) * kMR;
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

}  // namespace

bool conv2d_direct_supported(const ConvGeometry& g) { return g.stride == 1; }

void conv2d_forward_direct(const float* x, const float* w, const float* b, float* y,
                           const ConvGeometry& g) {
  conv2d_direct(x, w, b, y, g, /*accumulate=*/false, /*relu=*/false);
}

void conv2d_relu_forward_direct(const float* x, const float* w, const float* b, float* y,
                                const ConvGeometry& g) {
  conv2d_direct(x, w, b, y, g, /*accumulate=*/false, /*relu=*/true);
}

void conv2d_backward_direct(const float* x, const float* w, const float* dy, float* dx, float* dw,
                            float* db, const ConvGeometry& g) {
  if (!dx || g.padding > g.dilation * (g.K - 1)) {
    conv2d_backward_tiled(x, w, dy, dx, dw, db, g);
    return;
  }
  conv2d_backward_tiled(x, w, dy, nullptr, dw, db, g);
  Buffer flipped;
  const ConvGeometry t = input_grad_as_conv(w, flipped, g);
  conv2d_direct(dy, flipped.data(), nullptr, dx, t, /*accumulate=*/true, /*relu=*/false);
}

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

}  // namespace roadfuse::nn
