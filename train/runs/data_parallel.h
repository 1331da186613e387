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

// FNV-1a 64 of the parameters' bytes in named order.
uint64_t weights_checksum(const nn::NamedTensors& parameters);

// Throws on every rank, the same message, when the ranks' weights_checksum differ:
// "train: the ranks' weights disagree <when>: rank 0 <hex>, rank 1 <hex>, ...".
void check_ranks_agree(const Communicator& group, const nn::NamedTensors& parameters,
                       const std::string& when);

}  // namespace roadfuse::train
