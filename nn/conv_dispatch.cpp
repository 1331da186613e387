// Dispatchers behind conv2d / conv_transpose2d: pick the fastest kernel for a geometry.
#include "nn/conv_kernels.h"

namespace roadfuse::nn {

void conv2d_forward(const float* x, const float* w, const float* b, float* y,
                    const ConvGeometry& g) {
  conv2d_forward_reference(x, w, b, y, g);
}

void conv2d_backward(const float* x, const float* w, const float* dy, float* dx, float* dw,
                     float* db, const ConvGeometry& g) {
  conv2d_backward_reference(x, w, dy, dx, dw, db, g);
}

void conv_transpose2d_forward(const float* x, const float* w, const float* b, float* y,
                              const ConvGeometry& g) {
  conv_transpose2d_forward_reference(x, w, b, y, g);
}

void conv_transpose2d_backward(const float* x, const float* w, const float* dy, float* dx,
                               float* dw, float* db, const ConvGeometry& g) {
  conv_transpose2d_backward_reference(x, w, dy, dx, dw, db, g);
}

}  // namespace roadfuse::nn
