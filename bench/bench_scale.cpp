// bench_scale: the two costs of a data-parallel training step, as JSON lines (bench/scale.sh).
//
//   mpirun -np N bench_scale [--bases 16,32,64] [--batch 4] [--height 128] [--width 416] [--reps 3]
//
// For each base: the early-fusion RGB+ADI thesis U-Net (depth 4, 4 input channels); every rank
// times its share of one global batch (batch / N images: forward, BCE, backward) and the
// gradient allreduce of the whole model (train::sum_gradients: one flat buffer of P floats plus
// one flag per tensor). Rank 0 prints medians over --reps after one warm-up: compute_s (rank
// 0's; mean_rank_compute_s over the ranks),
// allreduce_s, the bytes summed per step and the bandwidth the allreduce reached. Started
// without mpirun, N = 1 and the allreduce costs nothing (it is skipped).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <sstream>
#include <string>
#include <vector>

#include "fusion/model.h"
#include "nn/autograd.h"
#include "nn/ops.h"
#include "nn/rng.h"
#include "nn/tensor.h"
#include "nn/threads.h"
#include "train/runs/data_parallel.h"
#include "train/runs/distributed.h"

using namespace roadfuse;

namespace {

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

std::vector<int> int_list(const std::string& text) {
  std::vector<int> out;
  std::stringstream ss(text);
  for (std::string item; std::getline(ss, item, ',');) out.push_back(std::stoi(item));
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  train::MpiSession mpi(argc, argv);
  nn::set_num_threads(train::default_threads_per_rank());  // as roadfuse: the host's cores / its ranks
  const train::Communicator& world = train::world();
  std::vector<int> bases = {16, 32, 64};
  int batch = 4, height = 128, width = 416, reps = 3;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string key = argv[i], value = argv[i + 1];
    if (key == "--bases") bases = int_list(value);
    else if (key == "--batch") batch = std::stoi(value);
    else if (key == "--height") height = std::stoi(value);
    else if (key == "--width") width = std::stoi(value);
    else if (key == "--reps") reps = std::stoi(value);
    else {
      std::fprintf(stderr, "bench_scale: unknown option %s\n", key.c_str());
      return 2;
    }
  }
  const int ranks = world.size();
  const auto [first, last] = train::batch_shard(0, batch, world.rank(), ranks);
  const int64_t shard = last - first;
  for (const int base : bases) {
    fusion::ModelOptions options;
    options.topology = "early";
    options.inputs = {"rgb", "adi"};
    options.base = base;
    fusion::FusionModel model(options);
    const nn::NamedTensors parameters = model.named_parameters();
    int64_t params = 0;
    for (const auto& [name, p] : parameters) params += p.numel();
    nn::Rng rng(1);
    nn::Tensor input = nn::Tensor::empty({std::max<int64_t>(shard, 1), 4, height, width});
    for (int64_t i = 0; i < input.numel(); ++i) input.data()[i] = rng.uniform();
    nn::Tensor road = nn::Tensor::zeros({input.size(0), 1, height, width});
    for (int64_t i = 0; i < road.numel(); i += 3) road.data()[i] = 1.0f;
    std::vector<double> compute, reduce;
    for (int rep = 0; rep <= reps; ++rep) {
      model.zero_grad();
      world.barrier();
      const double t0 = now_seconds();
      if (shard > 0) {
        nn::Tensor loss = nn::binary_cross_entropy_with_logits(model.forward(input), road, nn::Tensor(), 1.0f);
        loss.backward();
      }
      const double t1 = now_seconds();
      world.barrier();  // the allreduce alone, not the wait for the slowest rank's compute
      const double t2 = now_seconds();
      train::sum_gradients(world, parameters);
      const double t3 = now_seconds();
      if (rep == 0) continue;  // warm-up: the buffer pool and the flat buffer settle
      compute.push_back(t1 - t0);
      reduce.push_back(t3 - t2);
    }
    // Rank 0's compute, and the mean over the ranks (equal shards: close to rank 0's).
    const double own = median(compute);
    double sum[1] = {own};
    world.allreduce_sum(sum, 1);
    const uint64_t bytes = static_cast<uint64_t>(params + static_cast<int64_t>(parameters.size())) * 4;
    if (world.is_root()) {
      const double allreduce = median(reduce);
      std::printf(
          "{\"bench\":\"scale\",\"model\":\"early_rgb_adi\",\"base\":%d,\"params\":%lld,\"ranks\":%d,"
          "\"threads\":%d,\"batch\":%d,\"shard\":%lld,\"height\":%d,\"width\":%d,"
          "\"compute_s\":%.4f,\"mean_rank_compute_s\":%.4f,\"allreduce_s\":%.4f,\"bytes\":%llu,"
          "\"allreduce_GBps\":%.3f}\n",
          base, static_cast<long long>(params), ranks, nn::num_threads(), batch,
          static_cast<long long>(shard), height, width, own, sum[0] / ranks, allreduce,
          static_cast<unsigned long long>(bytes),
          ranks > 1 && allreduce > 0 ? static_cast<double>(bytes) / allreduce / 1e9 : 0.0);
      std::fflush(stdout);
    }
    nn::autograd::clear_tape();
  }
  return 0;
}
