#pragma once
// Sums across the replicas of data-parallel training, for batch norm's synchronised statistics
// (model.sync_bn). nn knows nothing of MPI: the trainer installs its communicator's sum for the
// duration of a data-parallel run (train/core/trainer.cpp); without one, every process normalises
// with its own batch's statistics, exactly as a single process does.
#include <cstdint>
#include <functional>

namespace roadfuse::nn {

// Replaces values[0..count) by their sum over all replicas, the same on each. Every replica
// calls it at the same points with the same count (same model, same tape).
using ReplicaSum = std::function<void(double* values, int64_t count)>;

// Installs `sum` for training-mode batch norm while the scope lives (not nested).
class ReplicaSumScope {
 public:
  explicit ReplicaSumScope(ReplicaSum sum);
  ~ReplicaSumScope();
  ReplicaSumScope(const ReplicaSumScope&) = delete;
  ReplicaSumScope& operator=(const ReplicaSumScope&) = delete;
};

// The installed sum, or null.
const ReplicaSum* replica_sum();

}  // namespace roadfuse::nn
