// Fast convolution kernels: row-tiled implicit GEMM for conv2d, GEMM + scatter for the
// non-overlapping transposed conv. See nn/conv_fast.h for the idea; the reference kernels in
// nn/conv_reference.cpp are the oracle they are tested against (tests/test_nn_fast_kernels.cpp).
//
// Parallelism: OpenMP over tasks (image x tile) with a static schedule, single-threaded GEMMs
// inside (Eigen runs sequentially inside an OpenMP region). A weight gradient either splits
// dw's rows over the threads or sums per-thread partials in thread order (conv2d_weight_grad),
// so results depend only on the thread count.
#include <omp.h>

#include <Eigen/Core>
#include <algorithm>
#include <cstdint>
#include <cstring>

#include "nn/allocator.h"
#include "nn/tensor.h"
#include "nn/conv_fast.h"
#include "nn/threads.h"

namespace roadfuse::nn {

void add_bias_grad(const float* dy, float* db, int N, int channels, int64_t pixels) {
  const int64_t work = int64_t{N} * channels * pixels;  // floats
  const int threads = std::max(1, std::min(threads_for(work, kParallelConvWork), channels));
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int o = 0; o < channels; ++o) {
    double total = 0.0;
    for (int n = 0; n < N; ++n) {
      const float* plane = dy + (int64_t{n} * channels + o) * pixels;
      total += Eigen::Map<const Eigen::VectorXf>(plane, pixels).sum();
    }
    db[o] += static_cast<float>(total);
  }
}

namespace {

using RowMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Strided = Eigen::OuterStride<>;
using MatrixMap = Eigen::Map<RowMatrix, Eigen::Unaligned, Strided>;
using ConstMatrixMap = Eigen::Map<const RowMatrix, Eigen::Unaligned, Strided>;

// Column tiles near this many floats keep the unfolded tile in L2/L3 ...
constexpr int64_t kTileFloats = int64_t{1} << 18;
// ... but at least this many columns, so the GEMM's packing of the weight is amortised.
constexpr int64_t kMinTileCols = 512;

int conv_threads(const ConvGeometry& g) {
  return threads_for(int64_t{g.N} * g.O * g.C * g.K * g.K * g.OH * g.OW, kParallelConvWork);
}

// A transposed conv's multiply-adds scale with its input pixels.
int conv_transpose_threads(const ConvGeometry& g) {
  return threads_for(int64_t{g.N} * g.O * g.C * g.K * g.K * g.H * g.W, kParallelConvWork);
}

struct Tiling {
  int rows = 1;   // output rows per tile
  int tiles = 1;  // tiles per image
  int tasks(int N) const { return N * tiles; }
};

// Splits `grid_h` rows of `grid_w` columns (each column `col_rows` floats tall) into tiles.
Tiling plan_tiles(int64_t col_rows, int grid_h, int grid_w, int N, int threads) {
  const int64_t target_cols = std::max(kMinTileCols, kTileFloats / std::max<int64_t>(col_rows, 1));
  int rows = static_cast<int>(std::clamp<int64_t>((target_cols + grid_w / 2) / grid_w, 1, grid_h));
  int tiles = (grid_h + rows - 1) / rows;
  // Enough tasks for every thread, and a multiple of the thread count when the rows allow.
  while (tiles < grid_h && (int64_t{N} * tiles < threads || (int64_t{N} * tiles) % threads != 0))
    ++tiles;
  rows = (grid_h + tiles - 1) / tiles;
  tiles = (grid_h + rows - 1) / rows;
  return {rows, tiles};
}

// col[(c*K + kh)*K + kw][(oh - oh0)*OW + ow] = x[c][oh*s - p + kh*d][ow*s - p + kw*d] (zero
// outside), for output rows [oh0, oh1) of one image.
void im2col_rows(const float* image, float* col, const ConvGeometry& g, int oh0, int oh1) {
  const int64_t cols = int64_t{oh1 - oh0} * g.OW;
  const int s = g.stride;
  for (int c = 0; c < g.C; ++c) {
    const float* plane = image + int64_t{c} * g.H * g.W;
    for (int kh = 0; kh < g.K; ++kh)
      for (int kw = 0; kw < g.K; ++kw) {
        float* row = col + ((int64_t{c} * g.K + kh) * g.K + kw) * cols;
        const int shift = kw * g.dilation - g.padding;
        // Output columns whose input column ow*s + shift lies inside [0, W).
        const int last = g.W - 1 - shift;
        const int hi = last < 0 ? 0 : std::min(g.OW, last / s + 1);
        const int lo = std::min(hi, shift >= 0 ? 0 : (-shift + s - 1) / s);
        for (int oh = oh0; oh < oh1; ++oh) {
          float* out = row + int64_t{oh - oh0} * g.OW;
          const int ih = oh * s - g.padding + kh * g.dilation;
          if (ih < 0 || ih >= g.H) {
            std::memset(out, 0, sizeof(float) * static_cast<std::size_t>(g.OW));
            continue;
          }
          const float* src = plane + int64_t{ih} * g.W + shift;
          for (int ow = 0; ow < lo; ++ow) out[ow] = 0.0f;
          if (s == 1) {
            std::memcpy(out + lo, src + lo, sizeof(float) * static_cast<std::size_t>(hi - lo));
          } else {
            for (int ow = lo; ow < hi; ++ow) out[ow] = src[int64_t{ow} * s];
          }
          for (int ow = hi; ow < g.OW; ++ow) out[ow] = 0.0f;
        }
      }
  }
}

// The adjoint of im2col_rows: adds each column entry onto the input pixel it was read from.
void col2im_rows_add(const float* col, float* image, const ConvGeometry& g, int oh0, int oh1) {
  const int64_t cols = int64_t{oh1 - oh0} * g.OW;
  const int s = g.stride;
  for (int c = 0; c < g.C; ++c) {
    float* plane = image + int64_t{c} * g.H * g.W;
    for (int kh = 0; kh < g.K; ++kh)
      for (int kw = 0; kw < g.K; ++kw) {
        const float* row = col + ((int64_t{c} * g.K + kh) * g.K + kw) * cols;
        const int shift = kw * g.dilation - g.padding;
        const int last = g.W - 1 - shift;
        const int hi = last < 0 ? 0 : std::min(g.OW, last / s + 1);
        const int lo = std::min(hi, shift >= 0 ? 0 : (-shift + s - 1) / s);
        for (int oh = oh0; oh < oh1; ++oh) {
          const int ih = oh * s - g.padding + kh * g.dilation;
          if (ih < 0 || ih >= g.H) continue;
          const float* in = row + int64_t{oh - oh0} * g.OW;
          float* dst = plane + int64_t{ih} * g.W + shift;
          for (int ow = lo; ow < hi; ++ow) dst[int64_t{ow} * s] += in[ow];
        }
      }
  }
}

// A 1x1, stride-1, unpadded conv reads its input directly as the column matrix.
bool is_pointwise(const ConvGeometry& g) { return g.K == 1 && g.stride == 1 && g.padding == 0; }


// out += partials[0] + partials[1] + ... (in thread order), parallel over elements.
void sum_partials_into(const float* partials, int count, int64_t size, float* out) {
  const int threads = threads_for(size * count, kParallelConvWork);
  const int64_t chunk = 4096;
  const int64_t chunks = (size + chunk - 1) / chunk;
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1 && chunks > 1)
  for (int64_t k = 0; k < chunks; ++k) {
    const int64_t begin = k * chunk, end = std::min(size, begin + chunk);
    for (int t = 0; t < count; ++t) {
      const float* p = partials + t * size;
      for (int64_t i = begin; i < end; ++i) out[i] += p[i];
    }
  }
}

// y (+)= conv2d(x, w) + b over row tiles; `accumulate` adds into y instead of assigning, `relu`
// clamps each finished tile at 0 (not with accumulate).
// Tasks write disjoint outputs and each is computed the same whichever thread runs it, so they are
// handed out dynamically: on a shared core the fast thread takes more tiles (bench/
// shared_machine.sh), and the result stays the same bits. The weight gradients below keep static
// schedules, because their per-thread partial sums must group the same tasks every run.
void conv2d_tiles(const float* x, const float* w, const float* b, float* y, const ConvGeometry& g,
                  bool accumulate, bool relu = false) {
  const int64_t col_rows = int64_t{g.C} * g.K * g.K;
  const int64_t out_pixels = int64_t{g.OH} * g.OW;
  const int64_t in_size = int64_t{g.C} * g.H * g.W;
  const int64_t out_size = int64_t{g.O} * out_pixels;
  const bool pointwise = is_pointwise(g);
  const int max_threads = conv_threads(g);
  const Tiling tiling = plan_tiles(col_rows, g.OH, g.OW, g.N, max_threads);
  const int tasks = tiling.tasks(g.N);
  const int threads = std::max(1, std::min(max_threads, tasks));
  const int64_t col_floats = pointwise ? 0 : col_rows * tiling.rows * g.OW;
  Buffer cols(static_cast<std::size_t>(col_floats * threads));
  const Eigen::Map<const RowMatrix> weight(w, g.O, col_rows);
#pragma omp parallel for schedule(dynamic) num_threads(threads) if (threads > 1)
  for (int task = 0; task < tasks; ++task) {
    const int n = task / tiling.tiles;
    const int oh0 = (task % tiling.tiles) * tiling.rows;
    const int oh1 = std::min(g.OH, oh0 + tiling.rows);
    const int64_t T = int64_t{oh1 - oh0} * g.OW;
    const float* col;
    int64_t col_stride;
    if (pointwise) {
      col = x + n * in_size + int64_t{oh0} * g.W;
      col_stride = int64_t{g.H} * g.W;
    } else {
      float* own = cols.data() + omp_get_thread_num() * col_floats;
      im2col_rows(x + n * in_size, own, g, oh0, oh1);
      col = own;
      col_stride = T;
    }
    const ConstMatrixMap colm(col, col_rows, T, Strided(col_stride));
    MatrixMap out(y + n * out_size + int64_t{oh0} * g.OW, g.O, T, Strided(out_pixels));
    if (accumulate)
      out.noalias() += weight * colm;
    else
      out.noalias() = weight * colm;
    if (b && relu)
      for (int o = 0; o < g.O; ++o) out.row(o).array() = (out.row(o).array() + b[o]).max(0.0f);
    else if (b)
      for (int o = 0; o < g.O; ++o) out.row(o).array() += b[o];
    else if (relu)
      out.array() = out.array().max(0.0f);
  }
}

// dw += sum over tiles of dy_tile [O, T] x col_tile^T [T, C*K*K].
//
// Two ways to share the work. With many output channels each thread owns a band of dw's rows
// and walks every tile (unfolding each tile once per thread, cheap next to a GEMM with that many
// rows), so no per-thread copy of dw is needed: for the deep layers of a base-64 U-Net those
// partials would be 75 MB of extra memory. Otherwise threads split the tiles and their partial
// sums are added in thread order. Either way the result depends only on the thread count.
void conv2d_weight_grad(const float* x, const float* dy, float* dw, const ConvGeometry& g) {
  const int64_t col_rows = int64_t{g.C} * g.K * g.K;
  const int64_t out_pixels = int64_t{g.OH} * g.OW;
  const int64_t in_size = int64_t{g.C} * g.H * g.W;
  const int64_t out_size = int64_t{g.O} * out_pixels;
  const int64_t dw_size = int64_t{g.O} * col_rows;
  const bool pointwise = is_pointwise(g);
  const int max_threads = conv_threads(g);
  const bool split_rows = max_threads > 1 && g.O >= 64 * max_threads && dw_size >= (1 << 16);
  const Tiling tiling = plan_tiles(col_rows, g.OH, g.OW, g.N, split_rows ? 1 : max_threads);
  const int tasks = tiling.tasks(g.N);
  const int threads = split_rows ? max_threads : std::max(1, std::min(max_threads, tasks));
  const int64_t col_floats = pointwise ? 0 : col_rows * tiling.rows * g.OW;
  Buffer cols(static_cast<std::size_t>(col_floats * threads));
  // The column matrix of one task, unfolded into this thread's buffer unless pointwise.
  auto task_cols = [&](int task, int thread, int64_t& T) {
    const int n = task / tiling.tiles;
    const int oh0 = (task % tiling.tiles) * tiling.rows;
    const int oh1 = std::min(g.OH, oh0 + tiling.rows);
    T = int64_t{oh1 - oh0} * g.OW;
    if (pointwise)
      return ConstMatrixMap(x + n * in_size + int64_t{oh0} * g.W, col_rows, T,
                            Strided(int64_t{g.H} * g.W));
    float* own = cols.data() + thread * col_floats;
    im2col_rows(x + n * in_size, own, g, oh0, oh1);
    return ConstMatrixMap(own, col_rows, T, Strided(T));
  };
  auto task_grad_out = [&](int task, int o0, int o1, int64_t T) {
    const int n = task / tiling.tiles;
    const int oh0 = (task % tiling.tiles) * tiling.rows;
    return ConstMatrixMap(dy + n * out_size + int64_t{o0} * out_pixels + int64_t{oh0} * g.OW,
                          o1 - o0, T, Strided(out_pixels));
  };
  if (split_rows) {
#pragma omp parallel num_threads(threads)
    {
      // Bands by the team actually running (fewer threads than asked for when nested).
      const int thread = omp_get_thread_num(), team = omp_get_num_threads();
      const int o0 = static_cast<int>(int64_t{g.O} * thread / team);
      const int o1 = static_cast<int>(int64_t{g.O} * (thread + 1) / team);
      Eigen::Map<RowMatrix> band(dw + int64_t{o0} * col_rows, o1 - o0, col_rows);
      for (int task = 0; task < tasks; ++task) {
        int64_t T = 0;
        const ConstMatrixMap colm = task_cols(task, thread, T);
        band.noalias() += task_grad_out(task, o0, o1, T) * colm.transpose();
      }
    }
    return;
  }
  Buffer partials(static_cast<std::size_t>(dw_size * threads));
  std::memset(partials.data(), 0, sizeof(float) * static_cast<std::size_t>(dw_size * threads));
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int task = 0; task < tasks; ++task) {
    const int thread = omp_get_thread_num();
    int64_t T = 0;
    const ConstMatrixMap colm = task_cols(task, thread, T);
    Eigen::Map<RowMatrix> partial(partials.data() + thread * dw_size, g.O, col_rows);
    partial.noalias() += task_grad_out(task, 0, g.O, T) * colm.transpose();
  }
  sum_partials_into(partials.data(), threads, dw_size, dw);
}

// dx += W^T dy through col2im, one image per task (any stride; tiles of one image overlap).
void conv2d_input_grad_col2im(const float* w, const float* dy, float* dx, const ConvGeometry& g) {
  const int64_t col_rows = int64_t{g.C} * g.K * g.K;
  const int64_t out_pixels = int64_t{g.OH} * g.OW;
  const int64_t in_size = int64_t{g.C} * g.H * g.W;
  const int64_t out_size = int64_t{g.O} * out_pixels;
  const Tiling tiling = plan_tiles(col_rows, g.OH, g.OW, 1, 1);
  const int threads = std::max(1, std::min(conv_threads(g), g.N));
  const int64_t col_floats = col_rows * tiling.rows * g.OW;
  Buffer cols(static_cast<std::size_t>(col_floats * threads));
  const Eigen::Map<const RowMatrix> weight(w, g.O, col_rows);
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int n = 0; n < g.N; ++n) {
    float* col = cols.data() + omp_get_thread_num() * col_floats;
    for (int tile = 0; tile < tiling.tiles; ++tile) {
      const int oh0 = tile * tiling.rows;
      const int oh1 = std::min(g.OH, oh0 + tiling.rows);
      const int64_t T = int64_t{oh1 - oh0} * g.OW;
      const ConstMatrixMap grad_out(dy + n * out_size + int64_t{oh0} * g.OW, g.O, T,
                                    Strided(out_pixels));
      Eigen::Map<RowMatrix> colm(col, col_rows, T);
      colm.noalias() = weight.transpose() * grad_out;
      col2im_rows_add(col, dx + n * in_size, g, oh0, oh1);
    }
  }
}

}  // namespace

void conv2d_forward_tiled(const float* x, const float* w, const float* b, float* y,
                          const ConvGeometry& g) {
  conv2d_tiles(x, w, b, y, g, /*accumulate=*/false);
}

void conv2d_relu_forward_tiled(const float* x, const float* w, const float* b, float* y,
                               const ConvGeometry& g) {
  conv2d_tiles(x, w, b, y, g, /*accumulate=*/false, /*relu=*/true);
}

void conv2d_backward_tiled(const float* x, const float* w, const float* dy, float* dx, float* dw,
                           float* db, const ConvGeometry& g) {
  if (db) add_bias_grad(dy, db, g.N, g.O, int64_t{g.OH} * g.OW);
  if (dw) conv2d_weight_grad(x, dy, dw, g);
  if (!dx) return;
  const int reach = g.dilation * (g.K - 1);
  if (g.stride != 1 || g.padding > reach) {
    conv2d_input_grad_col2im(w, dy, dx, g);
    return;
  }
  // Stride 1: dx is the conv of dy with the flipped, transposed kernel and padding
  // d*(K-1) - p, which runs on the same tiled path and needs no scatter.
  Buffer flipped;
  const ConvGeometry t = input_grad_as_conv(w, flipped, g);
  conv2d_tiles(dy, flipped.data(), nullptr, dx, t, /*accumulate=*/true);
}

ConvGeometry input_grad_as_conv(const float* w, Buffer& flipped, const ConvGeometry& g) {
  const int KK = g.K * g.K;
  flipped = Buffer(static_cast<std::size_t>(int64_t{g.C} * g.O * KK));
  for (int c = 0; c < g.C; ++c)
    for (int o = 0; o < g.O; ++o) {
      const float* src = w + (int64_t{o} * g.C + c) * KK;
      float* dst = flipped.data() + (int64_t{c} * g.O + o) * KK;
      for (int k = 0; k < KK; ++k) dst[k] = src[KK - 1 - k];
    }
  return input_grad_geometry(g);
}

ConvGeometry input_grad_geometry(const ConvGeometry& g) {
  ConvGeometry t;
  t.N = g.N;
  t.C = g.O;
  t.H = g.OH;
  t.W = g.OW;
  t.O = g.C;
  t.K = g.K;
  t.stride = 1;
  t.padding = g.dilation * (g.K - 1) - g.padding;
  t.dilation = g.dilation;
  t.OH = g.H;
  t.OW = g.W;
  return t;
}

bool conv_transpose2d_gemm_supported(const ConvGeometry& g) {
  return g.stride == g.K && g.padding == 0 && g.dilation == 1 && g.output_padding == 0;
}

void conv_transpose2d_forward_gemm(const float* x, const float* w, const float* b, float* y,
                                   const ConvGeometry& g) {
  const int K = g.K;
  const int64_t col_rows = int64_t{g.O} * K * K;
  const int64_t in_pixels = int64_t{g.H} * g.W;
  const int64_t in_size = int64_t{g.C} * in_pixels;
  const int64_t out_size = int64_t{g.O} * g.OH * g.OW;
  const int max_threads = conv_transpose_threads(g);
  const Tiling tiling = plan_tiles(col_rows, g.H, g.W, g.N, max_threads);
  const int tasks = tiling.tasks(g.N);
  const int threads = std::max(1, std::min(max_threads, tasks));
  const int64_t col_floats = col_rows * tiling.rows * g.W;
  Buffer cols(static_cast<std::size_t>(col_floats * threads));
  const Eigen::Map<const RowMatrix> weight(w, g.C, col_rows);  // [C, O*K*K]
  // Disjoint output tiles (stride == K): dynamic, as conv2d_tiles.
#pragma omp parallel for schedule(dynamic) num_threads(threads) if (threads > 1)
  for (int task = 0; task < tasks; ++task) {
    const int n = task / tiling.tiles;
    const int ih0 = (task % tiling.tiles) * tiling.rows;
    const int ih1 = std::min(g.H, ih0 + tiling.rows);
    const int64_t T = int64_t{ih1 - ih0} * g.W;
    float* col = cols.data() + omp_get_thread_num() * col_floats;
    const ConstMatrixMap input(x + n * in_size + int64_t{ih0} * g.W, g.C, T, Strided(in_pixels));
    Eigen::Map<RowMatrix> colm(col, col_rows, T);
    colm.noalias() = weight.transpose() * input;
    // Scatter: column (ih, iw) of row (o, kh, kw) lands on y[o][ih*K + kh][iw*K + kw].
    for (int o = 0; o < g.O; ++o) {
      const float bias = b ? b[o] : 0.0f;
      for (int ih = ih0; ih < ih1; ++ih)
        for (int kh = 0; kh < K; ++kh) {
          float* out = y + n * out_size + (int64_t{o} * g.OH + int64_t{ih} * K + kh) * g.OW;
          for (int kw = 0; kw < K; ++kw) {
            const float* src = col + ((int64_t{o} * K + kh) * K + kw) * T + int64_t{ih - ih0} * g.W;
            for (int iw = 0; iw < g.W; ++iw) out[int64_t{iw} * K + kw] = src[iw] + bias;
          }
        }
    }
  }
}

void conv_transpose2d_backward_gemm(const float* x, const float* w, const float* dy, float* dx,
                                    float* dw, float* db, const ConvGeometry& g) {
  if (db) add_bias_grad(dy, db, g.N, g.O, int64_t{g.OH} * g.OW);
  if (!dx && !dw) return;
  const int K = g.K;
  const int64_t col_rows = int64_t{g.O} * K * K;
  const int64_t in_pixels = int64_t{g.H} * g.W;
  const int64_t in_size = int64_t{g.C} * in_pixels;
  const int64_t out_size = int64_t{g.O} * g.OH * g.OW;
  const int64_t dw_size = int64_t{g.C} * col_rows;
  const int max_threads = conv_transpose_threads(g);
  const Tiling tiling = plan_tiles(col_rows, g.H, g.W, g.N, max_threads);
  const int tasks = tiling.tasks(g.N);
  const int threads = std::max(1, std::min(max_threads, tasks));
  const int64_t col_floats = col_rows * tiling.rows * g.W;
  Buffer cols(static_cast<std::size_t>(col_floats * threads));
  Buffer partials(dw ? static_cast<std::size_t>(dw_size * threads) : 0);
  if (dw)
    std::memset(partials.data(), 0, sizeof(float) * static_cast<std::size_t>(dw_size * threads));
  const Eigen::Map<const RowMatrix> weight(w, g.C, col_rows);
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int task = 0; task < tasks; ++task) {
    const int thread = omp_get_thread_num();
    const int n = task / tiling.tiles;
    const int ih0 = (task % tiling.tiles) * tiling.rows;
    const int ih1 = std::min(g.H, ih0 + tiling.rows);
    const int64_t T = int64_t{ih1 - ih0} * g.W;
    float* col = cols.data() + thread * col_floats;
    // Gather: the inverse of the forward scatter.
    for (int o = 0; o < g.O; ++o)
      for (int ih = ih0; ih < ih1; ++ih)
        for (int kh = 0; kh < K; ++kh) {
          const float* in = dy + n * out_size + (int64_t{o} * g.OH + int64_t{ih} * K + kh) * g.OW;
          for (int kw = 0; kw < K; ++kw) {
            float* dst = col + ((int64_t{o} * K + kh) * K + kw) * T + int64_t{ih - ih0} * g.W;
            for (int iw = 0; iw < g.W; ++iw) dst[iw] = in[int64_t{iw} * K + kw];
          }
        }
    const Eigen::Map<const RowMatrix> colm(col, col_rows, T);
    if (dx) {
      MatrixMap grad_in(dx + n * in_size + int64_t{ih0} * g.W, g.C, T, Strided(in_pixels));
      grad_in.noalias() += weight * colm;
    }
    if (dw) {
      const ConstMatrixMap input(x + n * in_size + int64_t{ih0} * g.W, g.C, T, Strided(in_pixels));
      Eigen::Map<RowMatrix> partial(partials.data() + thread * dw_size, g.C, col_rows);
      partial.noalias() += input * colm.transpose();
    }
  }
  if (dw) sum_partials_into(partials.data(), threads, dw_size, dw);
}

}  // namespace roadfuse::nn
