// Shape ops: concat, slice_channels, pad2d, crop2d. Each forward copies values; each backward
// adds the output gradient back onto the elements it was copied from.
#include <algorithm>
#include <stdexcept>
#include <string>
#include <vector>

#include "nn/autograd.h"
#include "nn/ops.h"
#include "nn/threads.h"

namespace roadfuse::nn {

namespace {

void require_nchw(const char* op, const Tensor& x) {
  if (!x.defined() || x.rank() != 4)
    throw std::invalid_argument(std::string(op) + ": input must be 4-D NCHW, got " +
                                (x.defined() ? shape_str(x.shape()) : "undefined"));
}

// For one padded axis: the source index of every output index, or -1 for a constant pad.
std::vector<int64_t> pad_sources(const char* axis, int64_t size, int before, int after,
                                 PadMode mode) {
  if (before < 0 || after < 0)
    throw std::invalid_argument(std::string("pad2d: ") + axis +
                                " padding must be >= 0 (use crop2d to cut), got " +
                                std::to_string(before) + ", " + std::to_string(after));
  if (mode == PadMode::Reflect && (before >= size || after >= size))
    throw std::invalid_argument(std::string("pad2d: reflect padding of ") + axis +
                                " must be smaller than its size " + std::to_string(size) +
                                ", got " + std::to_string(before) + ", " + std::to_string(after));
  if (mode == PadMode::Replicate && size == 0 && before + after > 0)
    throw std::invalid_argument(std::string("pad2d: cannot replicate-pad an empty ") + axis);
  std::vector<int64_t> source(static_cast<std::size_t>(size + before + after));
  for (int64_t o = 0; o < static_cast<int64_t>(source.size()); ++o) {
    int64_t i = o - before;
    if (i < 0 || i >= size) {
      switch (mode) {
        case PadMode::Zeros:
          i = -1;
          break;
        case PadMode::Replicate:
          i = std::clamp<int64_t>(i, 0, size - 1);
          break;
        case PadMode::Reflect:
          i = i < 0 ? -i : 2 * (size - 1) - i;
          break;
      }
    }
    source[static_cast<std::size_t>(o)] = i;
  }
  return source;
}

}  // namespace

Tensor concat(const std::vector<Tensor>& inputs, int dim) {
  if (inputs.empty()) throw std::invalid_argument("concat: no inputs");
  const Shape& first = inputs[0].shape();
  const int rank = static_cast<int>(first.size());
  const int d = dim < 0 ? dim + rank : dim;
  if (d < 0 || d >= rank)
    throw std::invalid_argument("concat: dim " + std::to_string(dim) + " out of range for shape " +
                                shape_str(first));
  Shape out_shape = first;
  out_shape[static_cast<std::size_t>(d)] = 0;
  for (std::size_t i = 0; i < inputs.size(); ++i) {
    const Shape& s = inputs[i].shape();
    bool compatible = static_cast<int>(s.size()) == rank;
    for (int k = 0; compatible && k < rank; ++k)
      if (k != d && s[static_cast<std::size_t>(k)] != first[static_cast<std::size_t>(k)])
        compatible = false;
    if (!compatible)
      throw std::invalid_argument("concat: input " + std::to_string(i) + " has shape " +
                                  shape_str(s) + ", which does not match " + shape_str(first) +
                                  " outside dim " + std::to_string(d));
    out_shape[static_cast<std::size_t>(d)] += s[static_cast<std::size_t>(d)];
  }
  int64_t outer = 1, inner = 1;
  for (int k = 0; k < d; ++k) outer *= first[static_cast<std::size_t>(k)];
  for (int k = d + 1; k < rank; ++k) inner *= first[static_cast<std::size_t>(k)];
  const int64_t out_row = out_shape[static_cast<std::size_t>(d)] * inner;

  Tensor output = Tensor::empty(out_shape);
  int64_t offset = 0;  // where input i starts within one output row
  std::vector<int64_t> offsets;
  for (const Tensor& t : inputs) {
    const int64_t row = t.size(d) * inner;
    const float* src = t.data();
    float* dst = output.data() + offset;
    const int threads = threads_for(outer * row, kParallelCopy);
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
    for (int64_t o = 0; o < outer; ++o) std::copy_n(src + o * row, row, dst + o * out_row);
    offsets.push_back(offset);
    offset += row;
  }
  if (autograd::should_record(inputs)) {
    autograd::record(output,
                     [inputs = inputs, output, offsets, outer, inner, out_row, d]() mutable {
                       const float* dy = output.grad();
                       for (std::size_t i = 0; i < inputs.size(); ++i) {
                         Tensor& t = inputs[i];
                         if (!t.requires_grad()) continue;
                         const int64_t row = t.size(d) * inner;
                         float* dx = t.grad();
                         const float* src = dy + offsets[i];
                         const int grad_threads = threads_for(outer * row, kParallelCopy);
#pragma omp parallel for schedule(static) num_threads(grad_threads) if (grad_threads > 1)
                         for (int64_t o = 0; o < outer; ++o)
                           for (int64_t j = 0; j < row; ++j)
                             dx[o * row + j] += src[o * out_row + j];
                       }
                     });
  }
  return output;
}

Tensor slice_channels(const Tensor& x, int64_t begin, int64_t end) {
  require_nchw("slice_channels", x);
  const int64_t N = x.size(0), C = x.size(1), plane = x.size(2) * x.size(3);
  if (begin < 0 || end > C || begin >= end)
    throw std::invalid_argument("slice_channels: range [" + std::to_string(begin) + ", " +
                                std::to_string(end) + ") is not a non-empty part of the " +
                                std::to_string(C) + " channels of " + shape_str(x.shape()));
  const int64_t width = (end - begin) * plane;
  Tensor output = Tensor::empty({N, end - begin, x.size(2), x.size(3)});
  const float* src = x.data();
  float* dst = output.data();
  const int threads = threads_for(N * width, kParallelCopy);
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int64_t n = 0; n < N; ++n)
    std::copy_n(src + (n * C + begin) * plane, width, dst + n * width);
  if (autograd::should_record({&x})) {
    autograd::record(output, [x = x, output, N, C, begin, plane, width]() mutable {
      const float* dy = output.grad();
      float* dx = x.grad();
      const int grad_threads = threads_for(N * width, kParallelCopy);
#pragma omp parallel for schedule(static) num_threads(grad_threads) if (grad_threads > 1)
      for (int64_t n = 0; n < N; ++n)
        for (int64_t j = 0; j < width; ++j) dx[(n * C + begin) * plane + j] += dy[n * width + j];
    });
  }
  return output;
}

Tensor pad2d(const Tensor& x, int top, int bottom, int left, int right, PadMode mode, float value) {
  require_nchw("pad2d", x);
  const int64_t planes = x.size(0) * x.size(1), H = x.size(2), W = x.size(3);
  const std::vector<int64_t> rows = pad_sources("height", H, top, bottom, mode);
  const std::vector<int64_t> cols = pad_sources("width", W, left, right, mode);
  const int64_t OH = static_cast<int64_t>(rows.size()), OW = static_cast<int64_t>(cols.size());
  Tensor output = Tensor::empty({x.size(0), x.size(1), OH, OW});
  const float* in = x.data();
  float* out = output.data();
  for (int64_t p = 0; p < planes; ++p)
    for (int64_t oy = 0; oy < OH; ++oy)
      for (int64_t ox = 0; ox < OW; ++ox) {
        const int64_t iy = rows[static_cast<std::size_t>(oy)];
        const int64_t ix = cols[static_cast<std::size_t>(ox)];
        out[(p * OH + oy) * OW + ox] = (iy < 0 || ix < 0) ? value : in[(p * H + iy) * W + ix];
      }
  if (autograd::should_record({&x})) {
    autograd::record(output, [x = x, output, rows, cols, planes, H, W, OH, OW]() mutable {
      const float* dy = output.grad();
      float* dx = x.grad();
      // Replicated and reflected pixels are read several times; their gradients add up.
      for (int64_t p = 0; p < planes; ++p)
        for (int64_t oy = 0; oy < OH; ++oy)
          for (int64_t ox = 0; ox < OW; ++ox) {
            const int64_t iy = rows[static_cast<std::size_t>(oy)];
            const int64_t ix = cols[static_cast<std::size_t>(ox)];
            if (iy >= 0 && ix >= 0) dx[(p * H + iy) * W + ix] += dy[(p * OH + oy) * OW + ox];
          }
    });
  }
  return output;
}

Tensor crop2d(const Tensor& x, int top, int left, int height, int width) {
  require_nchw("crop2d", x);
  const int64_t planes = x.size(0) * x.size(1), H = x.size(2), W = x.size(3);
  if (top < 0 || left < 0 || height < 1 || width < 1 || top + height > H || left + width > W)
    throw std::invalid_argument("crop2d: window rows [" + std::to_string(top) + ", " +
                                std::to_string(top + height) + ") x cols [" + std::to_string(left) +
                                ", " + std::to_string(left + width) + ") is not inside " +
                                shape_str(x.shape()));
  Tensor output = Tensor::empty({x.size(0), x.size(1), height, width});
  for (int64_t p = 0; p < planes; ++p)
    for (int64_t r = 0; r < height; ++r)
      std::copy_n(x.data() + (p * H + top + r) * W + left, width,
                  output.data() + (p * height + r) * width);
  if (autograd::should_record({&x})) {
    autograd::record(output, [x = x, output, planes, H, W, top, left, height, width]() mutable {
      const float* dy = output.grad();
      float* dx = x.grad();
      for (int64_t p = 0; p < planes; ++p)
        for (int64_t r = 0; r < height; ++r)
          for (int64_t c = 0; c < width; ++c)
            dx[(p * H + top + r) * W + left + c] += dy[(p * height + r) * width + c];
    });
  }
  return output;
}

}  // namespace roadfuse::nn
