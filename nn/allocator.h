#pragma once
// Float buffers for tensors: 64-byte aligned, large ones advised onto huge pages.
#include <cstddef>

namespace roadfuse::nn {

// Returns an uninitialised, 64-byte aligned buffer of n floats (nullptr for n == 0).
float* alloc_floats(std::size_t n);
// Releases a buffer from alloc_floats; n must be the size it was allocated with.
void free_floats(float* p, std::size_t n) noexcept;

// For everything else (cv::Mat, std::vector: the frames, LiDAR images and PNGs of the data
// path): makes glibc keep freed memory for the next allocation instead of returning each large
// block to the kernel (mmap threshold fixed at 32 MiB, the most it allows; heap trimming off),
// so a frame's full-resolution buffers do not page-fault in again for every frame (bench_infer
// measures the effect). Called once at the start of the programs (roadfuse, bench_infer); no-op without glibc.
// ROADFUSE_KEEP_FREED_MEMORY=0 leaves glibc's defaults (for measurements).
void keep_freed_memory();

}  // namespace roadfuse::nn
