#pragma once
// One knob for parallelism: our OpenMP loops and Eigen's GEMM share the same thread count and
// never nest (an op parallel over the batch runs single-threaded GEMMs inside).

namespace roadfuse::nn {

// n > 0 sets the count; n == 0 takes $ROADFUSE_THREADS, else the number of cores.
void set_num_threads(int n);
int num_threads();

}  // namespace roadfuse::nn
