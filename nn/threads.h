#pragma once
// One knob for parallelism: our OpenMP loops and Eigen's GEMM share the same thread count and
// never nest (an op parallel over the batch runs single-threaded GEMMs inside).
#include <cstdint>

namespace roadfuse::nn {

// The most threads we run (more would be a typo: this is a CPU trainer).
inline constexpr int kMaxThreads = 1024;

// n in 1..kMaxThreads sets the count; n == 0 takes $ROADFUSE_THREADS, else the number of cores.
// Anything else, here or in $ROADFUSE_THREADS, throws std::invalid_argument saying the range.
void set_num_threads(int n);
int num_threads();

// The thread count for a loop of `work` units: 1 when work < min_work (a parallel region would
// cost more than it saves, and on a busy machine far more), else num_threads(); a loop over
// fewer items than threads clamps that itself. Every "one thread below so much work" decision
// in nn/ goes through here with one of the thresholds below. They are part of the numerics: a
// loop that sums per-thread partials (the tiled weight gradient, the reference kernels) gives
// other last bits on 1 thread than on 2, so moving a threshold changes which convs' bits move.
int threads_for(int64_t work, int64_t min_work);

// The fast conv kernels (tiled, direct, transposed GEMM): multiply-adds of one conv (a
// gradcheck-sized conv on 2 threads of a busy machine took seconds). Their bias gradient and
// per-thread partial sums count floats against the same threshold.
inline constexpr int64_t kParallelConvWork = int64_t{1} << 20;
// The reference conv kernels: multiply-adds, N*O*C*K*K*max(H*W, OH*OW).
inline constexpr int64_t kParallelReferenceConvWork = int64_t{1} << 18;
// Per-element arithmetic (unary ops and their backward, max-pool, batch norm, Adam): more than
// 2^16 elements run in parallel.
inline constexpr int64_t kParallelElements = (int64_t{1} << 16) + 1;
// Memory-bound passes over floats (the shape ops' copies, zero-filling a gradient, the ReLU's
// backward mask with its bias sum): more than 2^18 floats run in parallel.
inline constexpr int64_t kParallelCopy = (int64_t{1} << 18) + 1;

}  // namespace roadfuse::nn
