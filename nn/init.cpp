// PyTorch's default initialisations (torch.nn.init), drawn from our own Rng.
#include <cmath>
#include <stdexcept>

#include "nn/layers.h"

namespace roadfuse::nn {

int64_t fan_in(const Tensor& weight) {
  if (!weight.defined() || weight.rank() < 2)
    throw std::invalid_argument("fan_in: weight needs at least 2 dims, got " +
                                (weight.defined() ? shape_str(weight.shape()) : "undefined"));
  int64_t receptive = 1;
  for (int d = 2; d < weight.rank(); ++d) receptive *= weight.size(d);
  return weight.size(1) * receptive;
}

namespace {
double kaiming_std(const Tensor& weight, double a) {
  const int64_t fan = fan_in(weight);
  if (fan <= 0)
    throw std::invalid_argument("kaiming init: zero fan_in for " + shape_str(weight.shape()));
  const double gain = std::sqrt(2.0 / (1.0 + a * a));
  return gain / std::sqrt(static_cast<double>(fan));
}
}  // namespace

void kaiming_uniform_(Tensor& weight, Rng& rng, double a) {
  const float bound = static_cast<float>(std::sqrt(3.0) * kaiming_std(weight, a));
  uniform_(weight, rng, -bound, bound);
}

void kaiming_normal_(Tensor& weight, Rng& rng, double a) {
  const double stddev = kaiming_std(weight, a);
  float* p = weight.data();
  for (int64_t i = 0; i < weight.numel(); ++i) p[i] = static_cast<float>(rng.normal(0.0, stddev));
}

void uniform_(Tensor& t, Rng& rng, float from, float to) {
  float* p = t.data();
  for (int64_t i = 0; i < t.numel(); ++i) p[i] = rng.uniform(from, to);
}

}  // namespace roadfuse::nn
