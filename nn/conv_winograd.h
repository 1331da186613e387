#pragma once
// Winograd F(2x2, 3x3) kernels for 3x3, stride-1, undilated conv2d (nn/conv_winograd.cpp).
// Same contracts as nn/conv_kernels.h: forward assigns y; the gradients *add* into dx / dw.
// Padding 0..2 is supported (the input gradient runs as a conv with padding 2 - p).
#include "nn/conv_kernels.h"

namespace roadfuse::nn {

bool conv2d_winograd_supported(const ConvGeometry& g);
void conv2d_forward_winograd(const float* x, const float* w, const float* b, float* y,
                             const ConvGeometry& g);
// dx += the input gradient (the Winograd conv of dy with the flipped, transposed kernel).
void conv2d_input_grad_winograd(const float* w, const float* dy, float* dx, const ConvGeometry& g);
// dw += the weight gradient.
void conv2d_weight_grad_winograd(const float* x, const float* dy, float* dw, const ConvGeometry& g);

}  // namespace roadfuse::nn
