#include "train/runs/data_parallel.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>
#include <vector>

#include "data/hash.h"

namespace roadfuse::train {

std::pair<int64_t, int64_t> batch_shard(int64_t begin, int64_t end, int rank, int size) {
  const int64_t n = end - begin;
  return {begin + n * rank / size, begin + n * (rank + 1) / size};
}

void sum_gradients(const Communicator& group, const nn::NamedTensors& parameters) {
  if (group.size() <= 1) return;
  int64_t total = 0;
  for (const auto& [name, p] : parameters) total += p.numel();
  const int64_t flags = static_cast<int64_t>(parameters.size());
  // Kept between steps: a base-64 model's buffer is 124 MB.
  static std::vector<float> flat;
  flat.resize(static_cast<std::size_t>(total + flags));
  int64_t offset = 0;
  for (std::size_t i = 0; i < parameters.size(); ++i) {
    const nn::Tensor& p = parameters[i].second;
    const std::size_t bytes = sizeof(float) * static_cast<std::size_t>(p.numel());
    const float* g = p.grad();
    if (g) std::memcpy(flat.data() + offset, g, bytes);
    else std::memset(flat.data() + offset, 0, bytes);
    flat[static_cast<std::size_t>(total) + i] = g ? 1.0f : 0.0f;
    offset += p.numel();
  }
  group.allreduce_sum(flat.data(), total + flags);
  offset = 0;
  for (std::size_t i = 0; i < parameters.size(); ++i) {
    nn::Tensor p = parameters[i].second;
    if (flat[static_cast<std::size_t>(total) + i] > 0.0f)
      std::memcpy(p.grad(), flat.data() + offset, sizeof(float) * static_cast<std::size_t>(p.numel()));
    offset += p.numel();
  }
}

void check_batch_covers_ranks(int64_t batch, int ranks) {
  if (ranks <= 1 || batch >= ranks) return;
  throw std::runtime_error("train.batch: " + std::to_string(batch) + " samples per batch for " + std::to_string(ranks) +
                           " data-parallel ranks: every rank needs at least one sample of each batch (its "
                           "batch-norm statistics and its share of the gradient); set train.batch to at least " +
                           std::to_string(ranks) + " or start fewer ranks");
}

namespace {
bool is_running_statistic(const std::string& name) {
  const auto ends_with = [&](const std::string& tail) {
    return name.size() >= tail.size() && name.compare(name.size() - tail.size(), tail.size(), tail) == 0;
  };
  return ends_with("running_mean") || ends_with("running_var");
}
}  // namespace

void average_batch_norm_statistics(const Communicator& group, const nn::NamedTensors& buffers) {
  if (group.size() <= 1) return;
  std::vector<double> flat;
  for (const auto& [name, b] : buffers)
    if (is_running_statistic(name)) flat.insert(flat.end(), b.data(), b.data() + b.numel());
  if (flat.empty()) return;
  group.allreduce_sum(flat.data(), static_cast<int64_t>(flat.size()));
  std::size_t offset = 0;
  for (const auto& [name, b] : buffers) {
    if (!is_running_statistic(name)) continue;
    nn::Tensor t = b;
    float* values = t.data();
    for (int64_t i = 0; i < t.numel(); ++i)
      values[i] = static_cast<float>(flat[offset++] / static_cast<double>(group.size()));
  }
}

uint64_t weights_checksum(const nn::NamedTensors& parameters) {
  uint64_t hash = 0xcbf29ce484222325ull;
  for (const auto& [name, p] : parameters)
    hash = data::fnv1a64(std::string_view(reinterpret_cast<const char*>(p.data()),
                                          sizeof(float) * static_cast<std::size_t>(p.numel())),
                         hash);
  return hash;
}

void check_ranks_agree(const Communicator& group, const nn::NamedTensors& parameters,
                       const std::string& when) {
  if (group.size() <= 1) return;
  const std::vector<uint64_t> sums = group.allgather(weights_checksum(parameters));
  if (std::all_of(sums.begin(), sums.end(), [&](uint64_t s) { return s == sums[0]; })) return;
  std::string list;
  for (std::size_t r = 0; r < sums.size(); ++r)
    list += (r ? ", rank " : "rank ") + std::to_string(r) + " " + data::hex64(sums[r]);
  throw std::runtime_error("train: the ranks' weights disagree " + when + " (checksums " + list +
                           "): the ranks must start from the same checkpoint and take the same "
                           "steps; is every rank reading the same run folder?");
}

}  // namespace roadfuse::train
