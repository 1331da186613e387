#pragma once
// Float buffers for tensors: 64-byte aligned, large ones advised onto huge pages.
#include <cstddef>

namespace roadfuse::nn {

// Returns an uninitialised, 64-byte aligned buffer of n floats (nullptr for n == 0).
float* alloc_floats(std::size_t n);
// Releases a buffer from alloc_floats; n must be the size it was allocated with.
void free_floats(float* p, std::size_t n) noexcept;

}  // namespace roadfuse::nn
