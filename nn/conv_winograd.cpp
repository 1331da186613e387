// Winograd F(m x m, 3x3) convolution: see nn/conv_winograd.h for the algorithm, its parallel
// split and its error bound. Tested against the reference kernels in
// tests/test_nn_fast_kernels.cpp.
//
// The transforms run over whole tile rows with the tiles in the innermost, contiguous loop, so
// the compiler vectorises them (AVX-512 in a native build): a transform is a fixed small matrix
// applied to rows of floats, each output row a combination of input rows whose zero
// coefficients vanish at compile time and whose +-1 ones need no multiply.
#include "nn/conv_winograd.h"

#include <omp.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <utility>
#include <vector>

#include "nn/conv_fast.h"
#include "nn/tensor.h"
#include "nn/threads.h"

namespace roadfuse::nn {

namespace {

// Lavin & Gray's F(4x4, 3x3), interpolation points 0, +-1, +-2, infinity.
struct F4 {
  static constexpr int m = 4, a = 6;
  static constexpr float BT[6][6] = {{4, 0, -5, 0, 1, 0},  {0, -4, -4, 1, 1, 0},
                                     {0, 4, -4, -1, 1, 0}, {0, -2, -1, 2, 1, 0},
                                     {0, 2, -1, -2, 1, 0}, {0, 4, 0, -5, 0, 1}};
  static constexpr float G[6][3] = {{1.0f / 4, 0, 0},
                                    {-1.0f / 6, -1.0f / 6, -1.0f / 6},
                                    {-1.0f / 6, 1.0f / 6, -1.0f / 6},
                                    {1.0f / 24, 1.0f / 12, 1.0f / 6},
                                    {1.0f / 24, -1.0f / 12, 1.0f / 6},
                                    {0, 0, 1}};
  static constexpr float AT[4][6] = {
      {1, 1, 1, 1, 1, 0}, {0, 1, -1, 2, -2, 0}, {0, 1, 1, 4, 4, 0}, {0, 1, -1, 8, -8, 1}};
  // A = AT^T, for the output gradient's transform A dY A^T.
  static constexpr float A[6][4] = {{1, 0, 0, 0}, {1, 1, 1, 1},   {1, -1, 1, -1},
                                    {1, 2, 4, 8}, {1, -2, 4, -8}, {0, 0, 0, 1}};
};

// F(2x2, 3x3), points 0, +-1, infinity.
struct F2 {
  static constexpr int m = 2, a = 4;
  static constexpr float BT[4][4] = {{1, 0, -1, 0}, {0, 1, 1, 0}, {0, -1, 1, 0}, {0, 1, 0, -1}};
  static constexpr float G[4][3] = {{1, 0, 0}, {0.5f, 0.5f, 0.5f}, {0.5f, -0.5f, 0.5f}, {0, 0, 1}};
  static constexpr float AT[2][4] = {{1, 1, 1, 0}, {0, 1, -1, -1}};
  static constexpr float A[4][2] = {{1, 0}, {1, 1}, {1, -1}, {0, -1}};
};

// s += M[R][C] * v, with the coefficient known at compile time.
template <const auto& M, int R, int C>
inline void madd(float& s, float v) {
  constexpr float k = M[R][C];
  if constexpr (k == 1.0f)
    s += v;
  else if constexpr (k == -1.0f)
    s -= v;
  else if constexpr (k != 0.0f)
    s += k * v;
}

// sum_c M[R][c] * in[c * in_stride + x].
template <const auto& M, int R, int... C>
inline float combine(const float* __restrict in, int64_t in_stride, int x,
                     std::integer_sequence<int, C...>) {
  float s = -0.0f;  // -0 + v == v exactly, so the first term needs no add
  (madd<M, R, C>(s, in[C * in_stride + x]), ...);
  return s;
}

template <const auto& M, int R, int Cols>
inline void apply_row(const float* __restrict in, int64_t in_stride, float* __restrict dst,
                      int n) {
  for (int x = 0; x < n; ++x)
    dst[x] = combine<M, R>(in, in_stride, x, std::make_integer_sequence<int, Cols>{});
}

template <const auto& M, int Cols, int... R>
inline void apply_rows_each(const float* __restrict in, int64_t in_stride, float* __restrict out,
                            int64_t out_stride, int n, std::integer_sequence<int, R...>) {
  (apply_row<M, R, Cols>(in, in_stride, out + R * out_stride, n), ...);
}

// out[r * out_stride + x] = sum_c M[r][c] * in[c * in_stride + x] for r < Rows, x < n.
template <const auto& M, int Rows, int Cols>
inline void apply_rows(const float* __restrict in, int64_t in_stride, float* __restrict out,
                       int64_t out_stride, int n) {
  apply_rows_each<M, Cols>(in, in_stride, out, out_stride, n,
                           std::make_integer_sequence<int, Rows>{});
}

using RowMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Strided = Eigen::OuterStride<>;
using MatrixMap = Eigen::Map<RowMatrix, Eigen::Unaligned, Strided>;
using ConstMatrixMap = Eigen::Map<const RowMatrix, Eigen::Unaligned, Strided>;

// A chunk's transformed tiles take at most about this many floats (input and output side), so
// they stay in the last-level cache between the transforms and the GEMMs.
constexpr int64_t kChunkFloats = int64_t{1} << 21;

// The tile grid of a conv and its split into chunks of whole tile rows.
struct Grid {
  int tiles_h = 0, tiles_w = 0;  // tiles per image, down and across
  int64_t rows = 0;              // tile rows over the batch: N * tiles_h
  int64_t chunk_rows = 0;        // tile rows per chunk
  int64_t chunk_tiles = 0;       // chunk_rows * tiles_w: the column stride of a chunk's matrices
};

template <class F>
Grid plan_grid(const ConvGeometry& g, int64_t left_channels, int64_t right_channels) {
  Grid grid;
  grid.tiles_h = (g.OH + F::m - 1) / F::m;
  grid.tiles_w = (g.OW + F::m - 1) / F::m;
  grid.rows = int64_t{g.N} * grid.tiles_h;
  const int64_t per_row = int64_t{F::a} * F::a * (left_channels + right_channels) * grid.tiles_w;
  grid.chunk_rows = std::clamp<int64_t>(kChunkFloats / std::max<int64_t>(per_row, 1), 1, grid.rows);
  grid.chunk_tiles = grid.chunk_rows * grid.tiles_w;
  return grid;
}

int winograd_threads(const ConvGeometry& g) {
  return threads_for(int64_t{g.N} * g.O * g.C * 9 * g.OH * g.OW, kParallelConvWork);
}

// Per-thread scratch of the transforms: a few tile rows.
struct Scratch {
  std::vector<float> rows, vertical, phases;
};

// V[xi][c][t0 + tx] (xi stride C * chunk_tiles, channel stride chunk_tiles) for the tiles of tile
// row ty of image n and channel c: B^T d B of each tile.
template <class F>
void input_transform(const float* x, const ConvGeometry& g, const Grid& grid, int n, int ty, int c,
                     float* V, int64_t t0, Scratch& s) {
  constexpr int m = F::m, a = F::a;
  const int tw = grid.tiles_w;
  const int wp = m * tw + (a - m);  // the padded row read by the row's tiles
  s.rows.resize(static_cast<std::size_t>(a) * wp);
  s.vertical.resize(static_cast<std::size_t>(a) * wp);
  s.phases.resize(static_cast<std::size_t>(a) * tw);
  const float* plane = x + (int64_t{n} * g.C + c) * g.H * g.W;
  // Columns [lo, hi) of a padded row come from the image; the rest are zero.
  const int lo = std::min(wp, g.padding), hi = std::min(wp, g.padding + g.W);
  for (int r = 0; r < a; ++r) {
    float* row = s.rows.data() + int64_t{r} * wp;
    const int ih = ty * m - g.padding + r;
    if (ih < 0 || ih >= g.H) {
      std::memset(row, 0, sizeof(float) * static_cast<std::size_t>(wp));
      continue;
    }
    std::memset(row, 0, sizeof(float) * static_cast<std::size_t>(lo));
    std::memcpy(row + lo, plane + int64_t{ih} * g.W, sizeof(float) * static_cast<std::size_t>(hi - lo));
    std::memset(row + hi, 0, sizeof(float) * static_cast<std::size_t>(wp - hi));
  }
  // Down the columns: B^T d, every padded column at once.
  apply_rows<F::BT, a, a>(s.rows.data(), wp, s.vertical.data(), wp, wp);
  const int64_t xi_stride = int64_t{g.C} * grid.chunk_tiles;
  float* out = V + int64_t{c} * grid.chunk_tiles + t0;
  for (int kr = 0; kr < a; ++kr) {
    const float* v = s.vertical.data() + int64_t{kr} * wp;
    // Tile tx reads columns m*tx .. m*tx + a-1: split them into a rows over the tiles.
    for (int j = 0; j < a; ++j) {
      float* phase = s.phases.data() + int64_t{j} * tw;
      for (int tx = 0; tx < tw; ++tx) phase[tx] = v[m * tx + j];
    }
    // Across: (B^T d) B, into xi = kr * a + k.
    apply_rows<F::BT, a, a>(s.phases.data(), tw, out + int64_t{kr} * a * xi_stride, xi_stride, tw);
  }
}

// The output gradient's A dY A^T into D[xi][o][t0 + tx] (xi stride O * chunk_tiles), the output
// tiles past OH, OW read as zero.
template <class F>
void output_grad_transform(const float* dy, const ConvGeometry& g, const Grid& grid, int n, int ty,
                           int o, float* D, int64_t t0, Scratch& s) {
  constexpr int m = F::m, a = F::a;
  const int tw = grid.tiles_w;
  const int wq = m * tw;
  s.rows.resize(static_cast<std::size_t>(m) * wq);
  s.vertical.resize(static_cast<std::size_t>(a) * wq);
  s.phases.resize(static_cast<std::size_t>(m) * tw);
  const float* plane = dy + (int64_t{n} * g.O + o) * g.OH * g.OW;
  for (int i = 0; i < m; ++i) {
    float* row = s.rows.data() + int64_t{i} * wq;
    const int oh = ty * m + i;
    if (oh >= g.OH) {
      std::memset(row, 0, sizeof(float) * static_cast<std::size_t>(wq));
      continue;
    }
    std::memcpy(row, plane + int64_t{oh} * g.OW, sizeof(float) * static_cast<std::size_t>(g.OW));
    std::memset(row + g.OW, 0, sizeof(float) * static_cast<std::size_t>(wq - g.OW));
  }
  apply_rows<F::A, a, m>(s.rows.data(), wq, s.vertical.data(), wq, wq);
  const int64_t xi_stride = int64_t{g.O} * grid.chunk_tiles;
  float* out = D + int64_t{o} * grid.chunk_tiles + t0;
  for (int kr = 0; kr < a; ++kr) {
    const float* v = s.vertical.data() + int64_t{kr} * wq;
    for (int j = 0; j < m; ++j) {
      float* phase = s.phases.data() + int64_t{j} * tw;
      for (int tx = 0; tx < tw; ++tx) phase[tx] = v[m * tx + j];
    }
    apply_rows<F::A, a, m>(s.phases.data(), tw, out + int64_t{kr} * a * xi_stride, xi_stride, tw);
  }
}

// y (+)= A^T M A for the tiles of tile row ty of image n, output channel o (M[xi][o][t0 + tx]),
// plus the bias, clamped at 0 with relu.
template <class F>
void output_transform(const float* M, const ConvGeometry& g, const Grid& grid, int n, int ty,
                      int o, int64_t t0, const float* b, float* y, bool accumulate, bool relu,
                      Scratch& s) {
  constexpr int m = F::m, a = F::a;
  const int tw = grid.tiles_w;
  s.vertical.resize(static_cast<std::size_t>(m) * a * tw);  // [i][k][tx]
  s.phases.resize(static_cast<std::size_t>(m) * tw);
  s.rows.resize(static_cast<std::size_t>(m) * tw);
  const int64_t xi_stride = int64_t{g.O} * grid.chunk_tiles;
  const float* in = M + int64_t{o} * grid.chunk_tiles + t0;
  // Down: A^T M for each column k of the tiles (rows xi = kr * a + k).
  for (int k = 0; k < a; ++k)
    apply_rows<F::AT, m, a>(in + k * xi_stride, a * xi_stride, s.vertical.data() + int64_t{k} * tw,
                            int64_t{a} * tw, tw);
  const float bias = b ? b[o] : 0.0f;
  float* plane = y + (int64_t{n} * g.O + o) * g.OH * g.OW;
  for (int i = 0; i < m; ++i) {
    const int oh = ty * m + i;
    if (oh >= g.OH) break;
    // Across: (A^T M) A, then the m values of each tile to their columns.
    apply_rows<F::AT, m, a>(s.vertical.data() + int64_t{i} * a * tw, tw, s.phases.data(), tw, tw);
    float* row = s.rows.data();
    for (int j = 0; j < m; ++j) {
      const float* phase = s.phases.data() + int64_t{j} * tw;
      for (int tx = 0; tx < tw; ++tx) row[m * tx + j] = phase[tx];
    }
    float* dst = plane + int64_t{oh} * g.OW;
    if (accumulate)
      for (int ow = 0; ow < g.OW; ++ow) dst[ow] += row[ow];
    else if (relu)
      for (int ow = 0; ow < g.OW; ++ow) dst[ow] = std::max(row[ow] + bias, 0.0f);
    else
      for (int ow = 0; ow < g.OW; ++ow) dst[ow] = row[ow] + bias;
  }
}

// U[xi][o][c] = (G w[o][c] G^T)[xi].
template <class F>
void weight_transform(const float* w, float* U, int O, int C, int o) {
  constexpr int a = F::a;
  const int64_t xi_stride = int64_t{O} * C;
  for (int c = 0; c < C; ++c) {
    const float* k = w + (int64_t{o} * C + c) * 9;
    float t[a][3];
    for (int p = 0; p < a; ++p)
      for (int l = 0; l < 3; ++l)
        t[p][l] = F::G[p][0] * k[l] + F::G[p][1] * k[3 + l] + F::G[p][2] * k[6 + l];
    for (int p = 0; p < a; ++p)
      for (int q = 0; q < a; ++q)
        U[(p * a + q) * xi_stride + int64_t{o} * C + c] =
            t[p][0] * F::G[q][0] + t[p][1] * F::G[q][1] + t[p][2] * F::G[q][2];
  }
}

// The tile row `row` (over the batch) as image and tile row.
inline void split_row(const Grid& grid, int64_t row, int& n, int& ty) {
  n = static_cast<int>(row / grid.tiles_h);
  ty = static_cast<int>(row % grid.tiles_h);
}

template <class F>
void winograd_forward(const float* x, const float* w, const float* b, float* y,
                      const ConvGeometry& g, bool accumulate, bool relu) {
  constexpr int a = F::a, positions = F::a * F::a;
  const Grid grid = plan_grid<F>(g, g.C, g.O);
  const int threads = winograd_threads(g);
  Buffer U(static_cast<std::size_t>(positions) * g.O * g.C);
  Buffer V(static_cast<std::size_t>(positions * g.C * grid.chunk_tiles));
  Buffer M(static_cast<std::size_t>(positions * g.O * grid.chunk_tiles));
  const int64_t chunks = (grid.rows + grid.chunk_rows - 1) / grid.chunk_rows;
#pragma omp parallel num_threads(threads) if (threads > 1)
  {
    Scratch scratch;
#pragma omp for schedule(static)
    for (int o = 0; o < g.O; ++o) weight_transform<F>(w, U.data(), g.O, g.C, o);
    for (int64_t chunk = 0; chunk < chunks; ++chunk) {
      const int64_t row0 = chunk * grid.chunk_rows;
      const int64_t rows = std::min(grid.chunk_rows, grid.rows - row0);
      const int64_t tiles = rows * grid.tiles_w;
      // Items write disjoint parts of V, M and y: dynamic, as the other conv kernels' tasks.
#pragma omp for schedule(dynamic)
      for (int64_t item = 0; item < rows * g.C; ++item) {
        int n, ty;
        split_row(grid, row0 + item / g.C, n, ty);
        input_transform<F>(x, g, grid, n, ty, static_cast<int>(item % g.C), V.data(),
                           (item / g.C) * grid.tiles_w, scratch);
      }
#pragma omp for schedule(dynamic)
      for (int xi = 0; xi < positions; ++xi) {
        const Eigen::Map<const RowMatrix> u(U.data() + int64_t{xi} * g.O * g.C, g.O, g.C);
        const ConstMatrixMap v(V.data() + xi * int64_t{g.C} * grid.chunk_tiles, g.C, tiles,
                               Strided(grid.chunk_tiles));
        MatrixMap out(M.data() + xi * int64_t{g.O} * grid.chunk_tiles, g.O, tiles,
                      Strided(grid.chunk_tiles));
        out.noalias() = u * v;
      }
#pragma omp for schedule(dynamic)
      for (int64_t item = 0; item < rows * g.O; ++item) {
        int n, ty;
        split_row(grid, row0 + item / g.O, n, ty);
        output_transform<F>(M.data(), g, grid, n, ty, static_cast<int>(item % g.O),
                            (item / g.O) * grid.tiles_w, b, y, accumulate, relu, scratch);
      }
    }
  }
  (void)a;
}

// dw += sum over tiles of G^T [(A dY A^T) (.) (B^T d B)] G.
template <class F>
void winograd_weight_grad(const float* x, const float* dy, float* dw, const ConvGeometry& g) {
  constexpr int a = F::a, positions = F::a * F::a;
  const Grid grid = plan_grid<F>(g, g.C, g.O);
  const int threads = winograd_threads(g);
  Buffer V(static_cast<std::size_t>(positions * g.C * grid.chunk_tiles));
  Buffer D(static_cast<std::size_t>(positions * g.O * grid.chunk_tiles));
  Buffer dW(static_cast<std::size_t>(positions) * g.O * g.C);
  std::memset(dW.data(), 0, sizeof(float) * dW.size());
  const int64_t chunks = (grid.rows + grid.chunk_rows - 1) / grid.chunk_rows;
#pragma omp parallel num_threads(threads) if (threads > 1)
  {
    Scratch scratch;
    for (int64_t chunk = 0; chunk < chunks; ++chunk) {
      const int64_t row0 = chunk * grid.chunk_rows;
      const int64_t rows = std::min(grid.chunk_rows, grid.rows - row0);
      const int64_t tiles = rows * grid.tiles_w;
#pragma omp for schedule(dynamic) nowait
      for (int64_t item = 0; item < rows * g.C; ++item) {
        int n, ty;
        split_row(grid, row0 + item / g.C, n, ty);
        input_transform<F>(x, g, grid, n, ty, static_cast<int>(item % g.C), V.data(),
                           (item / g.C) * grid.tiles_w, scratch);
      }
#pragma omp for schedule(dynamic)
      for (int64_t item = 0; item < rows * g.O; ++item) {
        int n, ty;
        split_row(grid, row0 + item / g.O, n, ty);
        output_grad_transform<F>(dy, g, grid, n, ty, static_cast<int>(item % g.O), D.data(),
                                 (item / g.O) * grid.tiles_w, scratch);
      }
      // Each dW^[xi] is summed by one thread, chunk after chunk.
#pragma omp for schedule(dynamic)
      for (int xi = 0; xi < positions; ++xi) {
        Eigen::Map<RowMatrix> acc(dW.data() + int64_t{xi} * g.O * g.C, g.O, g.C);
        const ConstMatrixMap v(V.data() + xi * int64_t{g.C} * grid.chunk_tiles, g.C, tiles,
                               Strided(grid.chunk_tiles));
        const ConstMatrixMap d(D.data() + xi * int64_t{g.O} * grid.chunk_tiles, g.O, tiles,
                               Strided(grid.chunk_tiles));
        acc.noalias() += d * v.transpose();
      }
    }
    // Back to 3x3: dw[o][c] += G^T dW^ G.
    const int64_t xi_stride = int64_t{g.O} * g.C;
#pragma omp for schedule(static)
    for (int o = 0; o < g.O; ++o)
      for (int c = 0; c < g.C; ++c) {
        const float* src = dW.data() + int64_t{o} * g.C + c;
        float t[3][a];  // G^T dW^
        for (int k = 0; k < 3; ++k)
          for (int q = 0; q < a; ++q) {
            float s = 0.0f;
            for (int p = 0; p < a; ++p) s += F::G[p][k] * src[(p * a + q) * xi_stride];
            t[k][q] = s;
          }
        float* out = dw + (int64_t{o} * g.C + c) * 9;
        for (int k = 0; k < 3; ++k)
          for (int l = 0; l < 3; ++l) {
            float s = 0.0f;
            for (int q = 0; q < a; ++q) s += t[k][q] * F::G[q][l];
            out[k * 3 + l] += s;
          }
      }
  }
}

void forward(const float* x, const float* w, const float* b, float* y, const ConvGeometry& g,
             bool accumulate, bool relu, WinogradTile tile) {
  if (tile == WinogradTile::f4x4)
    winograd_forward<F4>(x, w, b, y, g, accumulate, relu);
  else
    winograd_forward<F2>(x, w, b, y, g, accumulate, relu);
}

template <class F>
double amplification(bool weight_grad) {
  constexpr int m = F::m, a = F::a;
  // (|B^T| 1 |B|)_pq = (row sums of |B^T|)_p (row sums of |B^T|)_q.
  double bsum[a];
  for (int p = 0; p < a; ++p) {
    bsum[p] = 0.0;
    for (int j = 0; j < a; ++j) bsum[p] += std::fabs(F::BT[p][j]);
  }
  double gmax[a], amax[a];
  for (int p = 0; p < a; ++p) {
    gmax[p] = 0.0;
    for (int k = 0; k < 3; ++k) gmax[p] = std::max<double>(gmax[p], std::fabs(F::G[p][k]));
    amax[p] = 0.0;
    for (int i = 0; i < m; ++i) amax[p] = std::max<double>(amax[p], std::fabs(F::AT[i][p]));
  }
  double worst = 0.0;
  if (!weight_grad) {
    for (int i = 0; i < m; ++i)
      for (int j = 0; j < m; ++j) {
        double s = 0.0;
        for (int p = 0; p < a; ++p)
          for (int q = 0; q < a; ++q)
            s += std::fabs(F::AT[i][p]) * std::fabs(F::AT[j][q]) * gmax[p] * gmax[q] * bsum[p] *
                 bsum[q];
        worst = std::max(worst, s);
      }
  } else {
    for (int k = 0; k < 3; ++k)
      for (int l = 0; l < 3; ++l) {
        double s = 0.0;
        for (int p = 0; p < a; ++p)
          for (int q = 0; q < a; ++q)
            s += std::fabs(F::G[p][k]) * std::fabs(F::G[q][l]) * amax[p] * amax[q] * bsum[p] *
                 bsum[q];
        worst = std::max(worst, s);
      }
  }
  return worst;
}

}  // namespace

bool conv2d_winograd_supported(const ConvGeometry& g) {
  return g.K == 3 && g.stride == 1 && g.dilation == 1 && g.padding >= 0 && g.padding <= 2 &&
         g.C > 0 && g.O > 0 && g.OH > 0 && g.OW > 0;
}

void conv2d_forward_winograd(const float* x, const float* w, const float* b, float* y,
                             const ConvGeometry& g, WinogradTile tile) {
  forward(x, w, b, y, g, /*accumulate=*/false, /*relu=*/false, tile);
}

void conv2d_relu_forward_winograd(const float* x, const float* w, const float* b, float* y,
                                  const ConvGeometry& g, WinogradTile tile) {
  forward(x, w, b, y, g, /*accumulate=*/false, /*relu=*/true, tile);
}

void conv2d_backward_winograd(const float* x, const float* w, const float* dy, float* dx,
                              float* dw, float* db, const ConvGeometry& g,
                              WinogradTile forward_tile, WinogradTile weight_tile) {
  if (db) add_bias_grad(dy, db, g.N, g.O, int64_t{g.OH} * g.OW);
  if (dw) {
    if (weight_tile == WinogradTile::f4x4)
      winograd_weight_grad<F4>(x, dy, dw, g);
    else
      winograd_weight_grad<F2>(x, dy, dw, g);
  }
  if (dx) {
    // dx = conv(dy, w flipped and transposed, padding 2 - p): itself a Winograd conv.
    Buffer flipped;
    const ConvGeometry t = input_grad_as_conv(w, flipped, g);
    forward(dy, flipped.data(), nullptr, dx, t, /*accumulate=*/true, /*relu=*/false, forward_tile);
  }
}

double winograd_amplification(WinogradTile tile) {
  return tile == WinogradTile::f4x4 ? amplification<F4>(false) : amplification<F2>(false);
}

double winograd_weight_amplification(WinogradTile tile) {
  return tile == WinogradTile::f4x4 ? amplification<F4>(true) : amplification<F2>(true);
}

}  // namespace roadfuse::nn
