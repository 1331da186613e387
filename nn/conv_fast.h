#pragma once
// Fast convolution kernels (nn/conv_fast.cpp), same contracts as the *_reference kernels in
// nn/conv_kernels.h: forward assigns `y`, backward adds into dx, dw, db (each may be nullptr).
//
// conv2d_*_tiled: implicit GEMM over tiles of output rows. Each task unfolds only a tile
// (about a megabyte) of the im2col matrix into a reused per-thread buffer and runs one
// single-threaded GEMM on it, so no image-sized column matrix is ever materialised and the
// tasks (batch x row tiles) keep both cores busy. Supports every geometry: the dispatcher runs
// it for every conv2d the direct kernels (nn/conv_direct.h) do not take, and the direct
// backward hands it the weight gradient of layers with < 64 reduction rows (C*K*K) and the
// input gradient when padding > dilation*(K-1).
//
// conv_transpose2d_*_gemm: the non-overlapping transposed conv (stride == K, no padding,
// dilation 1, no output padding; the U-Net's 2x2 stride-2 up-convolution) is exactly a GEMM,
// [O*K*K, C] x [C, pixels], followed by a scatter of every column into its KxK output block.
#include "nn/conv_kernels.h"
#include "nn/tensor.h"

namespace roadfuse::nn {

// db[o] += sum over batch and pixels of dy[n][o][:], each channel summed by one thread.
void add_bias_grad(const float* dy, float* db, int N, int channels, int64_t pixels);

void conv2d_forward_tiled(const float* x, const float* w, const float* b, float* y,
                          const ConvGeometry& g);
// conv2d_forward_tiled followed by a ReLU on each output tile.
void conv2d_relu_forward_tiled(const float* x, const float* w, const float* b, float* y,
                               const ConvGeometry& g);
void conv2d_backward_tiled(const float* x, const float* w, const float* dy, float* dx, float* dw,
                           float* db, const ConvGeometry& g);

// The stride-1 input gradient of conv2d as a forward conv: dx = conv(dy, w flipped and with
// in/out swapped, padding dilation*(K-1) - padding). Fills `flipped` ([C, O, K, K]) and returns
// that conv's geometry. Used by the tiled kernels (the direct kernel reads w flipped in place
// and needs only the geometry).
ConvGeometry input_grad_as_conv(const float* w, Buffer& flipped, const ConvGeometry& g);
// The geometry of that conv alone (stride 1, padding dilation*(K-1) - padding).
ConvGeometry input_grad_geometry(const ConvGeometry& g);

// True when the transposed conv is a plain GEMM + scatter.
bool conv_transpose2d_gemm_supported(const ConvGeometry& g);
void conv_transpose2d_forward_gemm(const float* x, const float* w, const float* b, float* y,
                                   const ConvGeometry& g);
void conv_transpose2d_backward_gemm(const float* x, const float* w, const float* dy, float* dx,
                                    float* dw, float* db, const ConvGeometry& g);

}  // namespace roadfuse::nn
