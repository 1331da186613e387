#pragma once
// Winograd convolution for the stride-1 3x3 conv2d (nn/conv_winograd.cpp), same contracts as the
// kernels in nn/conv_kernels.h: forward assigns `y`, backward adds into dx, dw, db.
//
// F(m x m, 3x3) computes an m x m output tile from an (m+2) x (m+2) input tile d as
//   Y = A^T [ (G g G^T) (.) (B^T d B) ] A
// with (.) the element-wise product: (m+2)^2 multiplies per tile and channel pair instead of
// 9 m^2 (F(4x4, 3x3): 36 instead of 144, a quarter; F(2x2, 3x3): 16 instead of 36). Summed over
// the input channels, each of the (m+2)^2 tile positions xi is one GEMM over all tiles:
//   M[xi] (O x tiles) = U[xi] (O x C) * V[xi] (C x tiles),  U = G g G^T,  V = B^T d B,
// run on Eigen's GEMM (AVX-512 when built for it). The gradients use the same transforms:
//   input gradient: the forward Winograd of the output gradient with the flipped, transposed
//     kernel (padding 2 - p), as the other stride-1 kernels do it;
//   weight gradient: dw = sum over tiles of G^T [ (A dY A^T) (.) (B^T d B) ] G, the adjoint of
//     the forward in g, so per xi one GEMM dW^[xi] (O x C) += D[xi] (O x tiles) * V[xi]^T.
//
// Work runs in chunks of whole tile rows, independent of the thread count: the threads transform
// a chunk's tiles (disjoint outputs), then take its GEMMs by xi, then its inverse transforms;
// every output and every dW^[xi] is summed by one thread in one fixed order (chunks in order), so
// the bits depend neither on the thread count nor on which thread ran what.
//
// Error (docs: bench/README.md "Winograd convolutions"): the transforms amplify rounding errors.
// For one output, with eps = 2^-24, S = sum over input channels c of (max |x| over the output's
// input tile) * sum |w[o][c]|, the computed y satisfies, to first order,
//   |y^ - y| <= (C + 4 (m+2)) * beta_m * eps * S
// with beta_m = winograd_amplification(m) (the transforms' absolute-value growth: F(4x4) 860.4,
// F(2x2) 16); the weight gradient likewise with its own beta (winograd_weight_amplification).
#include "nn/conv_kernels.h"

namespace roadfuse::nn {

// The output tile: F(2x2, 3x3) or F(4x4, 3x3).
enum class WinogradTile { f2x2, f4x4 };

// True when g is a conv2d these kernels take: 3x3, stride 1, dilation 1, padding 0..2.
bool conv2d_winograd_supported(const ConvGeometry& g);

// The tiles the engine uses (train.conv_algorithm winograd): F(2x2, 3x3) for all three passes.
// F(4x4) meets its bound and the 1e-4 kernel tolerance against the reference on every shape of
// tests/test_nn_winograd.cpp, but 3 Adam steps of the PyTorch-golden fixtures amplify its larger
// error past their 1e-4 (cross_add_siamese_bn's eval logits: 5.7e-3; with F(4x4) in forward and
// input gradient and F(2x2) in the weight gradient, single's third step: 0.12), where F(2x2)
// passes every fixture (tests/test_train_torch_golden.cpp).
inline constexpr WinogradTile kWinogradForwardTile = WinogradTile::f2x2;
inline constexpr WinogradTile kWinogradWeightGradTile = WinogradTile::f2x2;

void conv2d_forward_winograd(const float* x, const float* w, const float* b, float* y,
                             const ConvGeometry& g, WinogradTile tile = kWinogradForwardTile);
// y = max(0, conv2d(x, w) + b).
void conv2d_relu_forward_winograd(const float* x, const float* w, const float* b, float* y,
                                  const ConvGeometry& g,
                                  WinogradTile tile = kWinogradForwardTile);
// db through add_bias_grad (nn/conv_fast.h), dx and dw as above.
void conv2d_backward_winograd(const float* x, const float* w, const float* dy, float* dx,
                              float* dw, float* db, const ConvGeometry& g,
                              WinogradTile forward_tile = kWinogradForwardTile,
                              WinogradTile weight_tile = kWinogradWeightGradTile);

// beta_m of the bound above for the forward (and the input gradient):
// max over output (i, j) of sum_{p,q} |A^T|_ip |A^T|_jq max_{k,l}(|G|_pk |G|_ql) (|B^T| 1 |B|)_pq.
double winograd_amplification(WinogradTile tile);
// The weight gradient's: per tile, |dw^ - dw| <= L * beta' * eps * (sum |dY tile|) * max |d|,
// beta' = max over (k, l) of sum_{p,q} |G|_pk |G|_ql max_{i,j}(|A^T|_ip |A^T|_jq) (|B^T| 1 |B|)_pq.
double winograd_weight_amplification(WinogradTile tile);

}  // namespace roadfuse::nn
