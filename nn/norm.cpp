// batch_norm2d and dropout.
#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "nn/autograd.h"
#include "nn/ops.h"
#include "nn/replica_sum.h"
#include "nn/rng.h"
#include "nn/threads.h"

namespace roadfuse::nn {

namespace {

void require_channel_vector(const char* field, const Tensor& t, int64_t channels,
                            bool may_be_undefined) {
  if (!t.defined()) {
    if (may_be_undefined) return;
    throw std::invalid_argument(std::string("batch_norm2d: ") + field + " is undefined");
  }
  if (t.rank() != 1 || t.size(0) != channels)
    throw std::invalid_argument(std::string("batch_norm2d: ") + field + " must have shape [" +
                                std::to_string(channels) + "], got " + shape_str(t.shape()));
}

// One channel's plane of an NCHW tensor (not necessarily 64-byte aligned).
using PlaneMap = Eigen::Map<const Eigen::VectorXf>;
using PlaneOut = Eigen::Map<Eigen::VectorXf>;

const ReplicaSum* g_replica_sum = nullptr;

}  // namespace

ReplicaSumScope::ReplicaSumScope(ReplicaSum sum) {
  if (g_replica_sum) throw std::logic_error("ReplicaSumScope: a replica sum is installed already");
  g_replica_sum = new ReplicaSum(std::move(sum));
}

ReplicaSumScope::~ReplicaSumScope() {
  delete g_replica_sum;
  g_replica_sum = nullptr;
}

const ReplicaSum* replica_sum() { return g_replica_sum; }

Tensor batch_norm2d(const Tensor& x, const Tensor& weight, const Tensor& bias, Tensor& running_mean,
                    Tensor& running_var, bool training, float momentum, float eps) {
  if (!x.defined() || x.rank() != 4)
    throw std::invalid_argument("batch_norm2d: input must be 4-D NCHW, got " +
                                (x.defined() ? shape_str(x.shape()) : "undefined"));
  const int64_t N = x.size(0), C = x.size(1), plane = x.size(2) * x.size(3);
  const int64_t count = N * plane;  // values per channel
  require_channel_vector("weight", weight, C, true);
  require_channel_vector("bias", bias, C, true);
  require_channel_vector("running_mean", running_mean, C, false);
  require_channel_vector("running_var", running_var, C, false);
  if (training && count < 2)
    throw std::invalid_argument(
        "batch_norm2d: training needs more than one value per channel, "
        "got input " +
        shape_str(x.shape()));

  // Per channel: the mean subtracted and 1/sqrt(var + eps), kept for backward. Channels are
  // independent, so they are spread over threads; each channel's sums run in one fixed order
  // (a float sum per plane, the planes added in double), whatever the thread count.
  auto mean = std::make_shared<std::vector<float>>(static_cast<std::size_t>(C));
  auto invstd = std::make_shared<std::vector<float>>(static_cast<std::size_t>(C));
  const float* in = x.data();
  Tensor output = Tensor::empty(x.shape());
  float* out = output.data();
  const float* w_data = weight.defined() ? weight.data() : nullptr;
  const float* b_data = bias.defined() ? bias.data() : nullptr;
  float* rm_data = running_mean.data();
  float* rv_data = running_var.data();
  const int threads = threads_for(N * C * plane, kParallelElements);
  // Synchronised statistics (data parallelism with model.sync_bn): the same sums as below, each
  // added over the replicas before it is used, so that the replicas normalise with the
  // statistics of the whole global batch. `sync` is kept for backward, which sums likewise.
  std::shared_ptr<ReplicaSum> sync;
  double total_count = static_cast<double>(count);
  if (training && replica_sum()) {
    sync = std::make_shared<ReplicaSum>(*replica_sum());
    std::vector<double> sums(static_cast<std::size_t>(C) + 1, 0.0);
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
    for (int64_t c = 0; c < C; ++c)
      for (int64_t n = 0; n < N; ++n)
        sums[static_cast<std::size_t>(c)] += PlaneMap(in + (n * C + c) * plane, plane).sum();
    sums[static_cast<std::size_t>(C)] = static_cast<double>(count);
    (*sync)(sums.data(), C + 1);
    total_count = sums[static_cast<std::size_t>(C)];
    if (total_count < 2)
      throw std::invalid_argument("batch_norm2d: training needs more than one value per channel over the replicas");
    std::vector<double> squares(static_cast<std::size_t>(C), 0.0);
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
    for (int64_t c = 0; c < C; ++c) {
      const std::size_t ci = static_cast<std::size_t>(c);
      (*mean)[ci] = static_cast<float>(sums[ci] / total_count);
      for (int64_t n = 0; n < N; ++n)
        squares[ci] += (PlaneMap(in + (n * C + c) * plane, plane).array() - (*mean)[ci]).square().sum();
    }
    sync->operator()(squares.data(), C);
    for (int64_t c = 0; c < C; ++c) {
      const std::size_t ci = static_cast<std::size_t>(c);
      const double mu = sums[ci] / total_count;
      (*invstd)[ci] = static_cast<float>(1.0 / std::sqrt(squares[ci] / total_count + eps));
      rm_data[c] = static_cast<float>((1.0 - momentum) * rm_data[c] + momentum * mu);
      rv_data[c] = static_cast<float>((1.0 - momentum) * rv_data[c] +
                                      momentum * squares[ci] / (total_count - 1.0));
    }
  }
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int64_t c = 0; c < C; ++c) {
    const std::size_t ci = static_cast<std::size_t>(c);
    auto plane_of = [&](int64_t n) { return PlaneMap(in + (n * C + c) * plane, plane); };
    if (sync) {
      // mean and invstd are set above
    } else if (training) {
      double total = 0.0;
      for (int64_t n = 0; n < N; ++n) total += plane_of(n).sum();
      const double mu = total / static_cast<double>(count);
      const float mu_f = static_cast<float>(mu);
      double squares = 0.0;
      for (int64_t n = 0; n < N; ++n) squares += (plane_of(n).array() - mu_f).square().sum();
      const double biased_var = squares / static_cast<double>(count);
      (*mean)[ci] = mu_f;
      (*invstd)[ci] = static_cast<float>(1.0 / std::sqrt(biased_var + eps));
      // PyTorch normalises with the biased variance but tracks the unbiased one.
      const double unbiased_var = squares / static_cast<double>(count - 1);
      rm_data[c] = static_cast<float>((1.0 - momentum) * rm_data[c] + momentum * mu);
      rv_data[c] = static_cast<float>((1.0 - momentum) * rv_data[c] + momentum * unbiased_var);
    } else {
      (*mean)[ci] = rm_data[c];
      (*invstd)[ci] = static_cast<float>(1.0 / std::sqrt(static_cast<double>(rv_data[c]) + eps));
    }
    // y = (x - mu) * invstd * w + b = x * a + shift
    const float a = (*invstd)[ci] * (w_data ? w_data[c] : 1.0f);
    const float shift = (b_data ? b_data[c] : 0.0f) - (*mean)[ci] * a;
    for (int64_t n = 0; n < N; ++n)
      PlaneOut(out + (n * C + c) * plane, plane) = (plane_of(n).array() * a + shift).matrix();
  }

  if (autograd::should_record({&x, &weight, &bias})) {
    autograd::record(output, [x = x, weight = weight, bias = bias, output, mean, invstd, training,
                              N, C, plane, count, sync, total_count]() mutable {
      const float* dy = output.grad();
      const float* xv = x.data();
      float* dx = x.requires_grad() ? x.grad() : nullptr;
      float* dw = (weight.defined() && weight.requires_grad()) ? weight.grad() : nullptr;
      float* db = (bias.defined() && bias.requires_grad()) ? bias.grad() : nullptr;
      const float* w_values = weight.defined() ? weight.data() : nullptr;
      const int grad_threads = threads_for(N * C * plane, kParallelElements);
      // Synchronised: this replica's sums go into its weight and bias gradients (summed over
      // the replicas with every other gradient), their sum over the replicas into dx.
      std::vector<double> replica_sums;
      if (sync) {
        replica_sums.assign(2 * static_cast<std::size_t>(C), 0.0);
#pragma omp parallel for schedule(static) num_threads(grad_threads) if (grad_threads > 1)
        for (int64_t c = 0; c < C; ++c) {
          const std::size_t ci = static_cast<std::size_t>(c);
          double sum_dy = 0.0, sum_dy_x = 0.0;
          for (int64_t n = 0; n < N; ++n) {
            const int64_t o = (n * C + c) * plane;
            const PlaneMap g(dy + o, plane);
            sum_dy += g.sum();
            sum_dy_x += g.dot(PlaneMap(xv + o, plane));
          }
          replica_sums[2 * ci] = sum_dy;
          replica_sums[2 * ci + 1] = sum_dy_x;
          const double mu = (*mean)[ci], is = (*invstd)[ci];
          if (db) db[c] += static_cast<float>(sum_dy);
          if (dw) dw[c] += static_cast<float>(is * (sum_dy_x - mu * sum_dy));
        }
        (*sync)(replica_sums.data(), 2 * C);
      }
#pragma omp parallel for schedule(static) num_threads(grad_threads) if (grad_threads > 1)
      for (int64_t c = 0; c < C; ++c) {
        const std::size_t ci = static_cast<std::size_t>(c);
        const double mu = (*mean)[ci], is = (*invstd)[ci];
        // sum(dy * xhat) = is * (sum(dy * x) - mu * sum(dy))
        double sum_dy = 0.0, sum_dy_x = 0.0;
        if (sync) {
          sum_dy = replica_sums[2 * ci];
          sum_dy_x = replica_sums[2 * ci + 1];
        } else {
          for (int64_t n = 0; n < N; ++n) {
            const int64_t o = (n * C + c) * plane;
            const PlaneMap g(dy + o, plane);
            sum_dy += g.sum();
            sum_dy_x += g.dot(PlaneMap(xv + o, plane));
          }
        }
        const double sum_dy_xhat = is * (sum_dy_x - mu * sum_dy);
        if (!sync) {
          if (db) db[c] += static_cast<float>(sum_dy);
          if (dw) dw[c] += static_cast<float>(sum_dy_xhat);
        }
        if (!dx) continue;
        const double w = w_values ? w_values[c] : 1.0;
        // Training: the batch statistics depend on x too, which removes the mean of dy and its
        // component along xhat. Eval: the statistics are constants.
        const double values = sync ? total_count : static_cast<double>(count);
        const double mean_dy = training ? sum_dy / values : 0.0;
        const double mean_dy_xhat = training ? sum_dy_xhat / values : 0.0;
        // dx += w * is * (dy - mean_dy - xhat * mean_dy_xhat) = k_dy * dy + k_x * x + k_0
        const float k_dy = static_cast<float>(w * is);
        const float k_x = static_cast<float>(-w * is * is * mean_dy_xhat);
        const float k_0 = static_cast<float>(w * is * (mu * is * mean_dy_xhat - mean_dy));
        for (int64_t n = 0; n < N; ++n) {
          const int64_t o = (n * C + c) * plane;
          PlaneOut(dx + o, plane).array() += PlaneMap(dy + o, plane).array() * k_dy +
                                              PlaneMap(xv + o, plane).array() * k_x + k_0;
        }
      }
    });
  }
  return output;
}

Tensor dropout(const Tensor& x, float p, bool training, Rng& rng) {
  if (!(p >= 0.0f && p <= 1.0f))
    throw std::invalid_argument("dropout: p must be in [0, 1], got " + std::to_string(p));
  if (!training || p == 0.0f) return x;
  // mask[i] is 0 for a dropped value and 1/(1-p) for a kept one (all zero when p == 1).
  const int64_t n = x.numel();
  auto mask = std::make_shared<std::vector<float>>(static_cast<std::size_t>(n));
  const float keep_scale = p < 1.0f ? 1.0f / (1.0f - p) : 0.0f;
  for (int64_t i = 0; i < n; ++i)
    (*mask)[static_cast<std::size_t>(i)] = rng.uniform() < 1.0f - p ? keep_scale : 0.0f;
  Tensor output = Tensor::empty(x.shape());
  const float* in = x.data();
  float* out = output.data();
  for (int64_t i = 0; i < n; ++i) out[i] = in[i] * (*mask)[static_cast<std::size_t>(i)];
  if (autograd::should_record({&x})) {
    autograd::record(output, [x = x, output, mask, n]() mutable {
      const float* dy = output.grad();
      float* dx = x.grad();
      for (int64_t i = 0; i < n; ++i) dx[i] += dy[i] * (*mask)[static_cast<std::size_t>(i)];
    });
  }
  return output;
}

}  // namespace roadfuse::nn
