// Float buffers for tensors, with a pool for large ones.
//
// Page faults dominate on the VMs we run on: a first write into fresh 4 KiB pages runs at about
// 0.4 GB/s against about 28 GB/s into reused memory. A training step allocates the same
// activation and gradient sizes every time, so large buffers (>= kPoolMin) freed by one step
// are kept and handed to the next: after the first step a steady-state step takes nothing
// fresh from the OS. Buffers of 2 MiB and more sit on 2 MiB boundaries and are advised onto
// huge pages. Requests are rounded up (to 64 KiB, or 2 MiB from 2 MiB on) and served only by an
// idle buffer of exactly that size: best-fit would let a small request steal the buffer a later,
// larger one needs, and one step would then never settle. With exact sizes, a repeated step
// finds every size it needs idle. Between steps nearly everything is idle (all activations of
// the last step), so the pool must not shrink just because it is large; only beyond kMaxIdle on
// a miss (shapes changed a lot) is it returned to the OS first. release_pooled_buffers()
// (nn/allocator_stats.h) hands idle memory back explicitly, e.g. after training a model.
// ROADFUSE_POOL=0 turns pooling off (for measurements).
#include <sys/mman.h>

#include <cstdlib>
#include <cstring>
#include <map>
#include <mutex>
#include <new>
#include <unordered_map>

#include "nn/allocator.h"
#include "nn/allocator_stats.h"

namespace roadfuse::nn {

namespace {
constexpr std::size_t kAlign = 64;
constexpr std::size_t kHugePage = std::size_t{2} << 20;
constexpr std::size_t kPoolMin = std::size_t{256} << 10;
constexpr std::size_t kPoolGranule = std::size_t{64} << 10;
constexpr std::size_t kMaxIdle = std::size_t{4} << 30;

void* allocate_from_os(std::size_t bytes) {
  const bool huge = bytes >= kHugePage;
  const std::size_t align = huge ? kHugePage : kAlign;
  bytes = (bytes + align - 1) / align * align;
  void* p = std::aligned_alloc(align, bytes);
  if (!p) throw std::bad_alloc();
  if (huge) madvise(p, bytes, MADV_HUGEPAGE);
  return p;
}

class Pool {
 public:
  Pool() {
    const char* env = std::getenv("ROADFUSE_POOL");
    enabled_ = !(env && std::strcmp(env, "0") == 0);
  }

  void* acquire(std::size_t bytes) {
    // Round so that near-equal sizes share buffers.
    const std::size_t granule = bytes >= kHugePage ? kHugePage : kPoolGranule;
    bytes = (bytes + granule - 1) / granule * granule;
    std::lock_guard<std::mutex> lock(mutex_);
    if (enabled_) {
      auto it = idle_.find(bytes);
      if (it != idle_.end()) {
        void* p = it->second;
        const std::size_t size = it->first;
        idle_.erase(it);
        idle_bytes_ -= size;
        live_.emplace(p, size);
        live_bytes_ += size;
        ++stats_.reused_allocations;
        return p;
      }
      if (idle_bytes_ > kMaxIdle) release_idle_locked();
    }
    void* p = allocate_from_os(bytes);
    live_.emplace(p, bytes);
    live_bytes_ += bytes;
    ++stats_.fresh_allocations;
    return p;
  }

  void release(void* p) {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = live_.find(p);
    const std::size_t size = it->second;
    live_.erase(it);
    live_bytes_ -= size;
    if (!enabled_) {
      std::free(p);
      return;
    }
    idle_.emplace(size, p);
    idle_bytes_ += size;
  }

  PoolStats stats() {
    std::lock_guard<std::mutex> lock(mutex_);
    PoolStats s = stats_;
    s.pooled_bytes = idle_bytes_;
    s.live_bytes = live_bytes_;
    return s;
  }

  void release_idle() {
    std::lock_guard<std::mutex> lock(mutex_);
    release_idle_locked();
  }

 private:
  void release_idle_locked() {
    for (auto& [size, p] : idle_) std::free(p);
    idle_.clear();
    idle_bytes_ = 0;
  }

  std::mutex mutex_;
  bool enabled_ = true;
  std::multimap<std::size_t, void*> idle_;
  std::unordered_map<void*, std::size_t> live_;
  std::size_t idle_bytes_ = 0, live_bytes_ = 0;
  PoolStats stats_;
};

// Never destroyed: tensors in static storage may be freed after main returns.
Pool& pool() {
  static Pool* instance = new Pool();
  return *instance;
}

}  // namespace

float* alloc_floats(std::size_t n) {
  if (n == 0) return nullptr;
  const std::size_t bytes = n * sizeof(float);
  if (bytes >= kPoolMin) return static_cast<float*>(pool().acquire(bytes));
  const std::size_t rounded = (bytes + kAlign - 1) / kAlign * kAlign;
  void* p = std::aligned_alloc(kAlign, rounded);
  if (!p) throw std::bad_alloc();
  return static_cast<float*>(p);
}

void free_floats(float* p, std::size_t n) noexcept {
  if (!p) return;
  if (n * sizeof(float) >= kPoolMin)
    pool().release(p);
  else
    std::free(p);
}

PoolStats pool_stats() { return pool().stats(); }

void release_pooled_buffers() { pool().release_idle(); }

}  // namespace roadfuse::nn
