#pragma once
// The pieces of synchronous data parallelism (mpirun -np N roadfuse train): which samples of a
// global batch a rank computes, the one allreduce of the gradients, and the check that every
// rank holds the same weights. train_model (train/core/trainer.cpp) uses them when its communicator
// has more than one rank; docs/SCALING.md describes the scheme.
#include <cstdint>
#include <string>
#include <utility>

#include "nn/module.h"
#include "train/runs/distributed.h"

namespace roadfuse::train {

// Rank `rank` of `size` computes samples [first, second) of the global batch [begin, end):
// contiguous, in rank order, sizes differing by at most one (a rank may get none).
std::pair<int64_t, int64_t> batch_shard(int64_t begin, int64_t end, int rank, int size);

// Sums every parameter's gradient over the ranks: one flat float buffer (the gradients in
// named order, then one has-gradient flag per parameter) and one MPI_Allreduce. A parameter
// that no rank gave a gradient keeps none, as in one process (the optimizer skips it).
void sum_gradients(const Communicator& group, const nn::NamedTensors& parameters);

// The global batch must give every rank a sample: throws, naming train.batch and the rank count,
// when batch < ranks (a rank without samples would keep its batch-norm statistics at their start
// and contribute nothing to the gradient).
void check_batch_covers_ranks(int64_t batch, int ranks);

// Replaces every batch-norm running statistic (buffers named *.running_mean, *.running_var) by
// its mean over the ranks, the same on each, so that the statistics rank 0 validates with and
// saves are those of every rank's shards, not of rank 0's alone. Without sync_bn each rank's
// statistics follow its own shards; their exponential averages are linear in the batch
// statistics, so the mean over ranks is what one process would hold up to the per-rank split.
// Other buffers (num_batches_tracked) are left alone.
void average_batch_norm_statistics(const Communicator& group, const nn::NamedTensors& buffers);

// FNV-1a 64 of the parameters' bytes in named order.
uint64_t weights_checksum(const nn::NamedTensors& parameters);

// Throws on every rank, the same message, when the ranks' weights_checksum differ:
// "train: the ranks' weights disagree <when>: rank 0 <hex>, rank 1 <hex>, ...".
void check_ranks_agree(const Communicator& group, const nn::NamedTensors& parameters,
                       const std::string& when);

}  // namespace roadfuse::train
