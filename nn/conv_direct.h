#pragma once
// Direct AVX-512 convolution for stride-1 conv2d (nn/conv_direct.cpp), same contracts as the
// kernels in nn/conv_kernels.h.
//
// No im2col: each task copies the rows of one image it needs into a zero-padded slab, and a
// register-blocked micro-kernel (8 output channels x 48 output pixels, 24 accumulators) reads
// the slab directly. With the slab rows padded to Wp = W + 2p, the output pixel q = oh * Wp + ow
// reads input q + kh*d*Wp + kw*d for every (kh, kw), so one 16-lane load serves 16 consecutive
// pixels even across output rows; the d*(K-1) pad columns of each row are computed and never
// stored (masked stores put each lane at its dense output address). Bias and ReLU are applied
// in the micro-kernel's last pass. The reduction runs in passes whose packed weights fit in L2;
// each output's sum runs over the input channels in one fixed order across them, and threads take
// whole tasks as they come free, so the result depends neither on the thread count nor on which
// thread ran what.
#include "nn/conv_kernels.h"

namespace roadfuse::nn {

// True when this build has the direct kernel (AVX-512) and g is a stride-1 conv2d. Without
// AVX-512 the functions below run the tiled kernels.
bool conv2d_direct_supported(const ConvGeometry& g);

void conv2d_forward_direct(const float* x, const float* w, const float* b, float* y,
                           const ConvGeometry& g);
// y = max(0, conv2d(x, w) + b).
void conv2d_relu_forward_direct(const float* x, const float* w, const float* b, float* y,
                                const ConvGeometry& g);
// db through add_bias_grad (nn/conv_fast.h). dw through the direct weight-gradient kernel of
// nn/conv_direct.cpp (lanes over output channels; threads take each task's reduction rows as
// they come free, each row's sum in task order, so it does not depend on the thread count
// either), except below 64 reduction rows (C*K*K < 64: a first conv's 1-4 input channels), where
// the tiled GEMM (conv2d_backward_tiled) measured faster.
// dx through the direct kernel as a stride-1 conv of dy with the flipped weight, read in place,
// except when padding > dilation*(K-1) (then dx is no such conv): conv2d_backward_tiled.
void conv2d_backward_direct(const float* x, const float* w, const float* dy, float* dx, float* dw,
                            float* db, const ConvGeometry& g);

// bf16 mixed precision (nn/precision.h): the same contracts and geometries, each product of bf16
// operands (round to nearest even) summed in fp32 by vdpbf16ps; the reduction runs over pairs of
// input channels (forward, input gradient) or of pixels (weight gradient), in a fixed order.
// The weight gradient below 64 reduction rows and an input gradient that is no stride-1 conv run
// in fp32 (the tiled kernels). Only when bf16_supported(); otherwise they throw std::logic_error.
void conv2d_forward_direct_bf16(const float* x, const float* w, const float* b, float* y,
                                const ConvGeometry& g);
void conv2d_relu_forward_direct_bf16(const float* x, const float* w, const float* b, float* y,
                                     const ConvGeometry& g);
void conv2d_backward_direct_bf16(const float* x, const float* w, const float* dy, float* dx,
                                 float* dw, float* db, const ConvGeometry& g);
// dst[i] = src[i] rounded to bf16 as the kernels round it (vcvtneps2bf16), as a float; the
// tests' oracle. Only when bf16_supported().
void round_to_bf16(const float* src, float* dst, int64_t n);

}  // namespace roadfuse::nn
