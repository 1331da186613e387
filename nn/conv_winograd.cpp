// Winograd F(2x2, 3x3) for 3x3, stride-1, undilated conv2d: forward and weight gradient.
// (The input gradient of such a conv is itself one: the conv of dy with the flipped kernel.)
//
// Each 2x2 output tile is A^T [ (G g G^T) . (B^T d B) ] A with d the 4x4 input patch, so the
// conv becomes 16 GEMMs [O, C] x [C, tiles], one per position xi of the 4x4 transformed tile:
// 16 * 2 * O * C * (OH*OW / 4) FLOPs instead of 18 * O * C * OH*OW, 2.25x fewer.
// The weight gradient is the adjoint of the same linear map in g:
//   dg = G^T [ sum over tiles (A dy A^T) . (B^T d B) ] G,
// again 16 GEMMs [O, tiles] x [tiles, C]. Work is split into tasks of (image, block of tile
// rows) with a static schedule; weight-gradient partials are per thread and summed in thread
// order, so results depend only on the thread count.
#include <omp.h>

#include <Eigen/Core>
#include <algorithm>
#include <cstdint>
#include <cstring>

#include "nn/allocator.h"
#include "nn/conv_fast.h"
#include "nn/tensor.h"
#include "nn/conv_winograd.h"
#include "nn/threads.h"

namespace roadfuse::nn {

namespace {

using RowMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

struct TilePlan {
  int tiles_h = 0, tiles_w = 0;  // 2x2 output tiles per image
  int rows = 1;                  // tile rows per task
  int blocks = 1;                // tasks per image
};

TilePlan plan(const ConvGeometry& g, int channels, int threads) {
  TilePlan p;
  p.tiles_h = (g.OH + 1) / 2;
  p.tiles_w = (g.OW + 1) / 2;
  const int64_t target = std::max<int64_t>(256, 65536 / std::max(channels, 1));
  p.rows = static_cast<int>(std::clamp<int64_t>((target + p.tiles_w / 2) / p.tiles_w, 1, p.tiles_h));
  p.blocks = (p.tiles_h + p.rows - 1) / p.rows;
  while (p.blocks < p.tiles_h &&
         (int64_t{g.N} * p.blocks < threads || (int64_t{g.N} * p.blocks) % threads != 0))
    ++p.blocks;
  p.rows = (p.tiles_h + p.blocks - 1) / p.blocks;
  p.blocks = (p.tiles_h + p.rows - 1) / p.rows;
  return p;
}

// U[xi][o][c] = (G g[o][c] G^T)[xi], G = [1 0 0; .5 .5 .5; .5 -.5 .5; 0 0 1].
void transform_weights(const float* w, float* U, int O, int C) {
  const int64_t plane = int64_t{O} * C;
  for (int o = 0; o < O; ++o)
    for (int c = 0; c < C; ++c) {
      const float* g = w + (int64_t{o} * C + c) * 9;
      float t[4][3];  // G g
      for (int j = 0; j < 3; ++j) {
        t[0][j] = g[j];
        t[1][j] = 0.5f * (g[j] + g[3 + j] + g[6 + j]);
        t[2][j] = 0.5f * (g[j] - g[3 + j] + g[6 + j]);
        t[3][j] = g[6 + j];
      }
      float* out = U + int64_t{o} * C + c;
      for (int i = 0; i < 4; ++i) {
        out[(i * 4 + 0) * plane] = t[i][0];
        out[(i * 4 + 1) * plane] = 0.5f * (t[i][0] + t[i][1] + t[i][2]);
        out[(i * 4 + 2) * plane] = 0.5f * (t[i][0] - t[i][1] + t[i][2]);
        out[(i * 4 + 3) * plane] = t[i][2];
      }
    }
}

// dw[o][c] += G^T dU[o][c] G (the adjoint of transform_weights).
void add_weight_grad(const float* dU, float* dw, int O, int C) {
  const int64_t plane = int64_t{O} * C;
  for (int o = 0; o < O; ++o)
    for (int c = 0; c < C; ++c) {
      const float* in = dU + int64_t{o} * C + c;
      float u[4][4];
      for (int xi = 0; xi < 16; ++xi) u[xi / 4][xi % 4] = in[xi * plane];
      float t[3][4];  // G^T u
      for (int j = 0; j < 4; ++j) {
        t[0][j] = u[0][j] + 0.5f * (u[1][j] + u[2][j]);
        t[1][j] = 0.5f * (u[1][j] - u[2][j]);
        t[2][j] = 0.5f * (u[1][j] + u[2][j]) + u[3][j];
      }
      float* out = dw + (int64_t{o} * C + c) * 9;
      for (int i = 0; i < 3; ++i) {
        out[i * 3 + 0] += t[i][0] + 0.5f * (t[i][1] + t[i][2]);
        out[i * 3 + 1] += 0.5f * (t[i][1] - t[i][2]);
        out[i * 3 + 2] += 0.5f * (t[i][1] + t[i][2]) + t[i][3];
      }
    }
}

// V[xi][c][t] = (B^T d B)[xi] for the input patches of tile rows [ty0, ty1) of one image,
// B^T = [1 0 -1 0; 0 1 1 0; 0 -1 1 0; 0 1 0 -1]. t runs over (ty - ty0) * tiles_w + tx.
void transform_input(const float* image, float* V, const ConvGeometry& g, const TilePlan& p,
                     int ty0, int ty1) {
  const int64_t T = int64_t{ty1 - ty0} * p.tiles_w;
  const int64_t plane = int64_t{g.C} * T;
  for (int c = 0; c < g.C; ++c) {
    const float* src = image + int64_t{c} * g.H * g.W;
    float* dst = V + int64_t{c} * T;
    for (int ty = ty0; ty < ty1; ++ty) {
      const int iy = 2 * ty - g.padding;
      for (int tx = 0; tx < p.tiles_w; ++tx) {
        const int ix = 2 * tx - g.padding;
        float d[4][4];
        if (iy >= 0 && iy + 4 <= g.H && ix >= 0 && ix + 4 <= g.W) {
          for (int i = 0; i < 4; ++i)
            for (int j = 0; j < 4; ++j) d[i][j] = src[int64_t{iy + i} * g.W + ix + j];
        } else {
          for (int i = 0; i < 4; ++i)
            for (int j = 0; j < 4; ++j) {
              const int y = iy + i, x = ix + j;
              d[i][j] = (y >= 0 && y < g.H && x >= 0 && x < g.W) ? src[int64_t{y} * g.W + x] : 0.0f;
            }
        }
        float t[4][4];  // B^T d
        for (int j = 0; j < 4; ++j) {
          t[0][j] = d[0][j] - d[2][j];
          t[1][j] = d[1][j] + d[2][j];
          t[2][j] = d[2][j] - d[1][j];
          t[3][j] = d[1][j] - d[3][j];
        }
        float* out = dst + int64_t{ty - ty0} * p.tiles_w + tx;
        for (int i = 0; i < 4; ++i) {
          out[(i * 4 + 0) * plane] = t[i][0] - t[i][2];
          out[(i * 4 + 1) * plane] = t[i][1] + t[i][2];
          out[(i * 4 + 2) * plane] = t[i][2] - t[i][1];
          out[(i * 4 + 3) * plane] = t[i][1] - t[i][3];
        }
      }
    }
  }
}

// y[o] (+)= A^T M[.][o][t] A + b[o] for the tiles of rows [ty0, ty1), A^T = [1 1 1 0; 0 1 -1 -1].
void transform_output(const float* M, float* image, const float* b, const ConvGeometry& g,
                      const TilePlan& p, int ty0, int ty1, bool accumulate) {
  const int64_t T = int64_t{ty1 - ty0} * p.tiles_w;
  const int64_t plane = int64_t{g.O} * T;
  for (int o = 0; o < g.O; ++o) {
    const float bias = b ? b[o] : 0.0f;
    const float* src = M + int64_t{o} * T;
    float* dst = image + int64_t{o} * g.OH * g.OW;
    for (int ty = ty0; ty < ty1; ++ty)
      for (int tx = 0; tx < p.tiles_w; ++tx) {
        const int64_t t = int64_t{ty - ty0} * p.tiles_w + tx;
        float m[4][4];
        for (int xi = 0; xi < 16; ++xi) m[xi / 4][xi % 4] = src[xi * plane + t];
        float r[2][4];  // A^T m
        for (int j = 0; j < 4; ++j) {
          r[0][j] = m[0][j] + m[1][j] + m[2][j];
          r[1][j] = m[1][j] - m[2][j] - m[3][j];
        }
        const float out[2][2] = {{r[0][0] + r[0][1] + r[0][2] + bias, r[0][1] - r[0][2] - r[0][3] + bias},
                                 {r[1][0] + r[1][1] + r[1][2] + bias, r[1][1] - r[1][2] - r[1][3] + bias}};
        const int oy = 2 * ty, ox = 2 * tx;
        for (int i = 0; i < 2 && oy + i < g.OH; ++i)
          for (int j = 0; j < 2 && ox + j < g.OW; ++j) {
            float& y = dst[int64_t{oy + i} * g.OW + ox + j];
            y = accumulate ? y + out[i][j] : out[i][j];
          }
      }
  }
}

// D[xi][o][t] = (A dy A^T)[xi] for the output tiles of rows [ty0, ty1) (zero beyond OH, OW).
void transform_output_grad(const float* dy, float* D, const ConvGeometry& g, const TilePlan& p,
                           int ty0, int ty1) {
  const int64_t T = int64_t{ty1 - ty0} * p.tiles_w;
  const int64_t plane = int64_t{g.O} * T;
  for (int o = 0; o < g.O; ++o) {
    const float* src = dy + int64_t{o} * g.OH * g.OW;
    float* dst = D + int64_t{o} * T;
    for (int ty = ty0; ty < ty1; ++ty)
      for (int tx = 0; tx < p.tiles_w; ++tx) {
        const int oy = 2 * ty, ox = 2 * tx;
        float e[2][2];
        for (int i = 0; i < 2; ++i)
          for (int j = 0; j < 2; ++j)
            e[i][j] = (oy + i < g.OH && ox + j < g.OW) ? src[int64_t{oy + i} * g.OW + ox + j] : 0.0f;
        // A e A^T with A = [1 0; 1 1; 1 -1; 0 -1].
        float r[4][2];
        for (int j = 0; j < 2; ++j) {
          r[0][j] = e[0][j];
          r[1][j] = e[0][j] + e[1][j];
          r[2][j] = e[0][j] - e[1][j];
          r[3][j] = -e[1][j];
        }
        float* out = dst + int64_t{ty - ty0} * p.tiles_w + tx;
        for (int i = 0; i < 4; ++i) {
          out[(i * 4 + 0) * plane] = r[i][0];
          out[(i * 4 + 1) * plane] = r[i][0] + r[i][1];
          out[(i * 4 + 2) * plane] = r[i][0] - r[i][1];
          out[(i * 4 + 3) * plane] = -r[i][1];
        }
      }
  }
}

void winograd_forward(const float* x, const float* w, const float* b, float* y,
                      const ConvGeometry& g, bool accumulate) {
  const TilePlan p = plan(g, g.C, num_threads());
  const int tasks = g.N * p.blocks;
  const int threads = std::max(1, std::min(num_threads(), tasks));
  const int64_t T_max = int64_t{p.rows} * p.tiles_w;
  const int64_t v_floats = 16 * int64_t{g.C} * T_max, m_floats = 16 * int64_t{g.O} * T_max;
  Buffer U(static_cast<std::size_t>(16 * int64_t{g.O} * g.C));
  transform_weights(w, U.data(), g.O, g.C);
  Buffer work(static_cast<std::size_t>((v_floats + m_floats) * threads));
  const int64_t in_size = int64_t{g.C} * g.H * g.W, out_size = int64_t{g.O} * g.OH * g.OW;
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int task = 0; task < tasks; ++task) {
    const int n = task / p.blocks;
    const int ty0 = (task % p.blocks) * p.rows, ty1 = std::min(p.tiles_h, ty0 + p.rows);
    const int64_t T = int64_t{ty1 - ty0} * p.tiles_w;
    float* V = work.data() + omp_get_thread_num() * (v_floats + m_floats);
    float* M = V + v_floats;
    transform_input(x + n * in_size, V, g, p, ty0, ty1);
    for (int xi = 0; xi < 16; ++xi) {
      const Eigen::Map<const RowMatrix> u(U.data() + xi * int64_t{g.O} * g.C, g.O, g.C);
      const Eigen::Map<const RowMatrix> v(V + xi * int64_t{g.C} * T, g.C, T);
      Eigen::Map<RowMatrix> m(M + xi * int64_t{g.O} * T, g.O, T);
      m.noalias() = u * v;
    }
    transform_output(M, y + n * out_size, b, g, p, ty0, ty1, accumulate);
  }
}

}  // namespace

bool conv2d_winograd_supported(const ConvGeometry& g) {
  return g.K == 3 && g.stride == 1 && g.dilation == 1 && g.padding <= 2;
}

void conv2d_forward_winograd(const float* x, const float* w, const float* b, float* y,
                             const ConvGeometry& g) {
  winograd_forward(x, w, b, y, g, /*accumulate=*/false);
}

void conv2d_input_grad_winograd(const float* w, const float* dy, float* dx,
                                const ConvGeometry& g) {
  Buffer flipped;
  const ConvGeometry t = input_grad_as_conv(w, flipped, g);
  winograd_forward(dy, flipped.data(), nullptr, dx, t, /*accumulate=*/true);
}

void conv2d_weight_grad_winograd(const float* x, const float* dy, float* dw,
                                 const ConvGeometry& g) {
  const TilePlan p = plan(g, std::max(g.C, g.O), num_threads());
  const int tasks = g.N * p.blocks;
  const int threads = std::max(1, std::min(num_threads(), tasks));
  const int64_t T_max = int64_t{p.rows} * p.tiles_w;
  const int64_t v_floats = 16 * int64_t{g.C} * T_max, d_floats = 16 * int64_t{g.O} * T_max;
  const int64_t du_floats = 16 * int64_t{g.O} * g.C;
  Buffer work(static_cast<std::size_t>((v_floats + d_floats) * threads));
  Buffer partials(static_cast<std::size_t>(du_floats * threads));
  std::memset(partials.data(), 0, sizeof(float) * static_cast<std::size_t>(du_floats * threads));
  const int64_t in_size = int64_t{g.C} * g.H * g.W, out_size = int64_t{g.O} * g.OH * g.OW;
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int task = 0; task < tasks; ++task) {
    const int thread = omp_get_thread_num();
    const int n = task / p.blocks;
    const int ty0 = (task % p.blocks) * p.rows, ty1 = std::min(p.tiles_h, ty0 + p.rows);
    const int64_t T = int64_t{ty1 - ty0} * p.tiles_w;
    float* V = work.data() + thread * (v_floats + d_floats);
    float* D = V + v_floats;
    transform_input(x + n * in_size, V, g, p, ty0, ty1);
    transform_output_grad(dy + n * out_size, D, g, p, ty0, ty1);
    float* dU = partials.data() + thread * du_floats;
    for (int xi = 0; xi < 16; ++xi) {
      const Eigen::Map<const RowMatrix> d(D + xi * int64_t{g.O} * T, g.O, T);
      const Eigen::Map<const RowMatrix> v(V + xi * int64_t{g.C} * T, g.C, T);
      Eigen::Map<RowMatrix> du(dU + xi * int64_t{g.O} * g.C, g.O, g.C);
      du.noalias() += d * v.transpose();
    }
  }
  for (int t = 1; t < threads; ++t) {
    Eigen::Map<Eigen::VectorXf> total(partials.data(), du_floats);
    total += Eigen::Map<const Eigen::VectorXf>(partials.data() + t * du_floats, du_floats);
  }
  add_weight_grad(partials.data(), dw, g.O, g.C);
}

}  // namespace roadfuse::nn
