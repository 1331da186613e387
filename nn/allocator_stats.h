#pragma once
// Introspection of the buffer pool behind nn/allocator.h (for benchmarks and tests).
#include <cstddef>
#include <cstdint>

namespace roadfuse::nn {

struct PoolStats {
  int64_t fresh_allocations = 0;  // large buffers that had to come from the OS
  std::size_t fresh_bytes = 0;    // their total size
  int64_t reused_allocations = 0; // large buffers served from the pool
  std::size_t pooled_bytes = 0;   // idle bytes held for reuse right now
  std::size_t live_bytes = 0;     // large-buffer bytes handed out right now
  std::size_t peak_live_bytes = 0;  // the most live_bytes since the last reset_pool_peaks()
  std::size_t peak_held_bytes = 0;  // the most live + pooled bytes (memory taken from the OS)
};

PoolStats pool_stats();
// Restarts peak_live_bytes and peak_held_bytes from the current values.
void reset_pool_peaks();
// Returns every idle pooled buffer to the OS.
void release_pooled_buffers();

}  // namespace roadfuse::nn
