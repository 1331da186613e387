// The reference convolution kernels: im2col + one Eigen GEMM per image, OpenMP over the batch.
//
// These are the test oracle for every fast kernel, so they favour the obvious over the quick.
// Each thread owns its column buffer; GEMMs inside the parallel loop run single-threaded
// (Eigen notices it is inside an OpenMP region), so threads never nest.
//
// Transposed conv is the adjoint of conv2d: with the weight [C,O,K,K] read as the OIHW weight of
// a conv from O channels (at OH x OW) to C channels (at H x W), the transposed forward is that
// conv's input-gradient and its backward is that conv's forward.
#include <omp.h>

#include <Eigen/Core>
#include <algorithm>
#include <vector>

#include "nn/conv_kernels.h"
#include "nn/threads.h"

namespace roadfuse::nn {

namespace {

using RowMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using MatrixMap = Eigen::Map<RowMatrix>;
using ConstMatrixMap = Eigen::Map<const RowMatrix>;

// The sliding-window geometry of one conv2d: `image` is its input, `grid` its output positions.
struct Window {
  int channels, image_h, image_w;
  int grid_h, grid_w;
  int K, stride, padding, dilation;
  int64_t rows() const { return int64_t{channels} * K * K; }
  int64_t cols() const { return int64_t{grid_h} * grid_w; }
};

// col[(c*K + ki)*K + kj][gy*grid_w + gx] = image[c][gy*stride - padding + ki*dilation][...],
// zero outside the image.
void im2col(const float* image, float* col, const Window& w) {
  for (int c = 0; c < w.channels; ++c)
    for (int ki = 0; ki < w.K; ++ki)
      for (int kj = 0; kj < w.K; ++kj) {
        float* row = col + ((int64_t{c} * w.K + ki) * w.K + kj) * w.cols();
        const float* plane = image + int64_t{c} * w.image_h * w.image_w;
        for (int gy = 0; gy < w.grid_h; ++gy) {
          const int iy = gy * w.stride - w.padding + ki * w.dilation;
          float* out = row + int64_t{gy} * w.grid_w;
          if (iy < 0 || iy >= w.image_h) {
            std::fill_n(out, w.grid_w, 0.0f);
            continue;
          }
          for (int gx = 0; gx < w.grid_w; ++gx) {
            const int ix = gx * w.stride - w.padding + kj * w.dilation;
            out[gx] = (ix >= 0 && ix < w.image_w) ? plane[int64_t{iy} * w.image_w + ix] : 0.0f;
          }
        }
      }
}

// The adjoint of im2col: adds every column entry back onto the pixel it was read from.
void col2im_add(const float* col, float* image, const Window& w) {
  for (int c = 0; c < w.channels; ++c)
    for (int ki = 0; ki < w.K; ++ki)
      for (int kj = 0; kj < w.K; ++kj) {
        const float* row = col + ((int64_t{c} * w.K + ki) * w.K + kj) * w.cols();
        float* plane = image + int64_t{c} * w.image_h * w.image_w;
        for (int gy = 0; gy < w.grid_h; ++gy) {
          const int iy = gy * w.stride - w.padding + ki * w.dilation;
          if (iy < 0 || iy >= w.image_h) continue;
          const float* in = row + int64_t{gy} * w.grid_w;
          for (int gx = 0; gx < w.grid_w; ++gx) {
            const int ix = gx * w.stride - w.padding + kj * w.dilation;
            if (ix >= 0 && ix < w.image_w) plane[int64_t{iy} * w.image_w + ix] += in[gx];
          }
        }
      }
}

// y[o][p] += b[o] for a [channels, pixels] plane set.
void add_bias(float* y, const float* b, int channels, int64_t pixels) {
  for (int o = 0; o < channels; ++o) {
    float* plane = y + o * pixels;
    for (int64_t p = 0; p < pixels; ++p) plane[p] += b[o];
  }
}

// db[o] += sum over the batch and pixels of dy[n][o][:], accumulated in double.
void add_bias_grad(const float* dy, float* db, int N, int channels, int64_t pixels) {
  for (int o = 0; o < channels; ++o) {
    double total = 0.0;
    for (int n = 0; n < N; ++n) {
      const float* plane = dy + (int64_t{n} * channels + o) * pixels;
      for (int64_t p = 0; p < pixels; ++p) total += plane[p];
    }
    db[o] += static_cast<float>(total);
  }
}

// The number of threads for_each_image will use: never more than images.
int image_threads(const ConvGeometry& g) {
  const int64_t work = int64_t{g.N} * g.O * g.C * g.K * g.K * std::max(g.H * g.W, g.OH * g.OW);
  return std::max(1, std::min(threads_for(work, kParallelReferenceConvWork), g.N));
}

// Runs body(n, thread) for every image with `threads` threads (thread < threads); per-thread
// partial weight gradients are summed in thread order afterwards, so the result depends only
// on the thread count.
template <class Body>
void for_each_image(int N, int threads, Body body) {
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int n = 0; n < N; ++n) body(n, omp_get_thread_num());
}

Window conv2d_window(const ConvGeometry& g) {
  return {g.C, g.H, g.W, g.OH, g.OW, g.K, g.stride, g.padding, g.dilation};
}

// For transposed conv: the conv2d whose input is y (O x OH x OW) and whose output is x (H x W).
Window conv_transpose2d_window(const ConvGeometry& g) {
  return {g.O, g.OH, g.OW, g.H, g.W, g.K, g.stride, g.padding, g.dilation};
}

void sum_partials(std::vector<RowMatrix>& partials, float* out) {
  if (partials.empty()) return;
  MatrixMap target(out, partials[0].rows(), partials[0].cols());
  for (const RowMatrix& p : partials) target += p;
}

}  // namespace

void conv2d_forward_reference(const float* x, const float* w, const float* b, float* y,
                              const ConvGeometry& g) {
  const Window win = conv2d_window(g);
  const int64_t in_size = int64_t{g.C} * g.H * g.W;
  const int64_t out_size = int64_t{g.O} * win.cols();
  const ConstMatrixMap weight(w, g.O, win.rows());
  const int threads = image_threads(g);
  std::vector<RowMatrix> cols(static_cast<std::size_t>(threads), RowMatrix(win.rows(), win.cols()));
  for_each_image(g.N, threads, [&](int n, int t) {
    RowMatrix& col = cols[static_cast<std::size_t>(t)];
    im2col(x + n * in_size, col.data(), win);
    MatrixMap out(y + n * out_size, g.O, win.cols());
    out.noalias() = weight * col;
    if (b) add_bias(y + n * out_size, b, g.O, win.cols());
  });
}

void conv2d_backward_reference(const float* x, const float* w, const float* dy, float* dx,
                               float* dw, float* db, const ConvGeometry& g) {
  const Window win = conv2d_window(g);
  const int64_t in_size = int64_t{g.C} * g.H * g.W;
  const int64_t out_size = int64_t{g.O} * win.cols();
  const ConstMatrixMap weight(w, g.O, win.rows());
  const int threads = image_threads(g);
  std::vector<RowMatrix> cols(static_cast<std::size_t>(threads), RowMatrix(win.rows(), win.cols()));
  std::vector<RowMatrix> dw_partials;
  if (dw) dw_partials.assign(static_cast<std::size_t>(threads), RowMatrix::Zero(g.O, win.rows()));
  for_each_image(g.N, threads, [&](int n, int t) {
    RowMatrix& col = cols[static_cast<std::size_t>(t)];
    const ConstMatrixMap grad_out(dy + n * out_size, g.O, win.cols());
    if (dw) {
      im2col(x + n * in_size, col.data(), win);
      dw_partials[static_cast<std::size_t>(t)].noalias() += grad_out * col.transpose();
    }
    if (dx) {
      col.noalias() = weight.transpose() * grad_out;
      col2im_add(col.data(), dx + n * in_size, win);
    }
  });
  if (dw) sum_partials(dw_partials, dw);
  if (db) add_bias_grad(dy, db, g.N, g.O, win.cols());
}

void conv_transpose2d_forward_reference(const float* x, const float* w, const float* b, float* y,
                                        const ConvGeometry& g) {
  const Window win = conv_transpose2d_window(g);
  const int64_t in_size = int64_t{g.C} * g.H * g.W;
  const int64_t out_size = int64_t{g.O} * g.OH * g.OW;
  const ConstMatrixMap weight(w, g.C, win.rows());  // [C, O*K*K]
  const int threads = image_threads(g);
  std::vector<RowMatrix> cols(static_cast<std::size_t>(threads), RowMatrix(win.rows(), win.cols()));
  for_each_image(g.N, threads, [&](int n, int t) {
    RowMatrix& col = cols[static_cast<std::size_t>(t)];
    const ConstMatrixMap input(x + n * in_size, g.C, win.cols());
    col.noalias() = weight.transpose() * input;
    float* out = y + n * out_size;
    std::fill_n(out, out_size, 0.0f);
    col2im_add(col.data(), out, win);
    if (b) add_bias(out, b, g.O, int64_t{g.OH} * g.OW);
  });
}

void conv_transpose2d_backward_reference(const float* x, const float* w, const float* dy, float* dx,
                                         float* dw, float* db, const ConvGeometry& g) {
  const Window win = conv_transpose2d_window(g);
  const int64_t in_size = int64_t{g.C} * g.H * g.W;
  const int64_t out_size = int64_t{g.O} * g.OH * g.OW;
  const ConstMatrixMap weight(w, g.C, win.rows());
  const int threads = image_threads(g);
  std::vector<RowMatrix> cols(static_cast<std::size_t>(threads), RowMatrix(win.rows(), win.cols()));
  std::vector<RowMatrix> dw_partials;
  if (dw) dw_partials.assign(static_cast<std::size_t>(threads), RowMatrix::Zero(g.C, win.rows()));
  for_each_image(g.N, threads, [&](int n, int t) {
    if (!dx && !dw) return;
    RowMatrix& col = cols[static_cast<std::size_t>(t)];
    im2col(dy + n * out_size, col.data(), win);
    if (dx) {
      MatrixMap grad_in(dx + n * in_size, g.C, win.cols());
      grad_in.noalias() += weight * col;
    }
    if (dw) {
      const ConstMatrixMap input(x + n * in_size, g.C, win.cols());
      dw_partials[static_cast<std::size_t>(t)].noalias() += input * col.transpose();
    }
  });
  if (dw) sum_partials(dw_partials, dw);
  if (db) add_bias_grad(dy, db, g.N, g.O, int64_t{g.OH} * g.OW);
}

}  // namespace roadfuse::nn
