// Float buffers for tensors, with a pool for large ones.
//
// Page faults dominate on the VMs we run on: a first write into fresh 4 KiB pages runs at about
// 0.4 GB/s against about 28 GB/s into reused memory. A training step allocates the same
// activation and gradient sizes every time, so large buffers (>= kPoolMin) freed by one step
// are kept and handed to the next: a steady-state step takes little or nothing fresh from the
// OS. Buffers of 2 MiB and more are mapped on 2 MiB boundaries and advised onto huge pages (a
// fault then costs one 2 MiB clear, not 512 small faults). Requests are rounded up (to 64 KiB,
// or 2 MiB from 2 MiB on) and served only by an idle buffer of exactly that size: best-fit
// would let a small request steal the buffer a later, larger one needs, and one step would
// then never settle.
//
// Exact sizes have a price: kept forever, the pool would end up holding, for every size, the
// most buffers of that size ever live at once, which is more than the most memory ever live at
// once (a training step frees two maps of one size right before it needs one twice as large;
// for a base-64 U-Net 1.69 GB held for a 1.22 GB peak). So the pool holds at most the most
// memory ever live plus an allowance (max(kIdleMin, kIdleShare of it)): when a miss would take
// it past that, idle buffers go back to the OS first, the longest idle first. A steady step then
// re-faults (on huge pages, at ~8 GB/s) only what did not fit, and nothing when all fits.
// ROADFUSE_POOL_IDLE=<share> overrides kIdleShare (for measurements).
// release_pooled_buffers() (nn/allocator_stats.h) hands all idle memory back, e.g. after
// training a model. ROADFUSE_POOL=0 turns pooling off (for measurements).
#include <sys/mman.h>
#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include <algorithm>
#include <cstdint>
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
constexpr double kIdleShare = 0.125;
constexpr std::size_t kIdleMin = std::size_t{256} << 20;

// `bytes` is already rounded (a multiple of 2 MiB when >= kHugePage).
void* allocate_from_os(std::size_t bytes) {
  if (bytes < kHugePage) {
    void* p = std::aligned_alloc(kAlign, (bytes + kAlign - 1) / kAlign * kAlign);
    if (!p) throw std::bad_alloc();
    return p;
  }
  // mmap directly (glibc may keep a freed chunk in its heap): over-map by 2 MiB, keep the
  // aligned middle.
  const std::size_t mapped = bytes + kHugePage;
  void* raw = mmap(nullptr, mapped, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (raw == MAP_FAILED) throw std::bad_alloc();
  const auto begin = reinterpret_cast<std::uintptr_t>(raw);
  const std::uintptr_t aligned = (begin + kHugePage - 1) / kHugePage * kHugePage;
  if (aligned > begin) munmap(raw, aligned - begin);
  const std::uintptr_t tail = aligned + bytes, end = begin + mapped;
  if (end > tail) munmap(reinterpret_cast<void*>(tail), end - tail);
  void* p = reinterpret_cast<void*>(aligned);
  madvise(p, bytes, MADV_HUGEPAGE);
  return p;
}

void release_to_os(void* p, std::size_t bytes) {
  if (bytes < kHugePage)
    std::free(p);
  else
    munmap(p, bytes);
}

class Pool {
 public:
  Pool() {
    const char* env = std::getenv("ROADFUSE_POOL");
    enabled_ = !(env && std::strcmp(env, "0") == 0);
    if (const char* share = std::getenv("ROADFUSE_POOL_IDLE")) idle_share_ = std::atof(share);
  }

  void* acquire(std::size_t bytes) {
    // Round so that near-equal sizes share buffers.
    const std::size_t granule = bytes >= kHugePage ? kHugePage : kPoolGranule;
    bytes = (bytes + granule - 1) / granule * granule;
    std::lock_guard<std::mutex> lock(mutex_);
    if (enabled_) {
      auto it = idle_.find(bytes);
      if (it != idle_.end()) {
        void* p = it->second.p;
        idle_.erase(it);
        idle_bytes_ -= bytes;
        take(p, bytes);
        ++stats_.reused_allocations;
        return p;
      }
      // Hold at most the most memory ever live plus an allowance: give back idle buffers (the
      // longest idle first) only as far as needed to stay under that with this new buffer.
      most_live_ = std::max(most_live_, live_bytes_ + bytes);
      const auto allowance = std::max(
          kIdleMin, static_cast<std::size_t>(idle_share_ * static_cast<double>(most_live_)));
      const std::size_t limit = most_live_ + allowance;
      trim_idle_locked(live_bytes_ + bytes >= limit ? 0 : limit - live_bytes_ - bytes);
    }
    void* p = allocate_from_os(bytes);
    take(p, bytes);
    ++stats_.fresh_allocations;
    stats_.fresh_bytes += bytes;
    return p;
  }

  void release(void* p) {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = live_.find(p);
    const std::size_t size = it->second;
    live_.erase(it);
    live_bytes_ -= size;
    if (!enabled_) {
      release_to_os(p, size);
      return;
    }
    idle_.emplace(size, Idle{p, releases_++});
    idle_bytes_ += size;
  }

  PoolStats stats() {
    std::lock_guard<std::mutex> lock(mutex_);
    PoolStats s = stats_;
    s.pooled_bytes = idle_bytes_;
    s.live_bytes = live_bytes_;
    return s;
  }

  void reset_peaks() {
    std::lock_guard<std::mutex> lock(mutex_);
    stats_.peak_live_bytes = live_bytes_;
    stats_.peak_held_bytes = live_bytes_ + idle_bytes_;
  }

  void release_idle() {
    std::lock_guard<std::mutex> lock(mutex_);
    trim_idle_locked(0);
  }

 private:
  void take(void* p, std::size_t bytes) {
    live_.emplace(p, bytes);
    live_bytes_ += bytes;
    stats_.peak_live_bytes = std::max(stats_.peak_live_bytes, live_bytes_);
    stats_.peak_held_bytes = std::max(stats_.peak_held_bytes, live_bytes_ + idle_bytes_);
  }

  // Returns idle buffers to the OS, the longest idle first, until at most `keep` bytes stay idle.
  // (A buffer idle for long is one the step does not need again soon; the largest first would
  // give back the activation sizes every layer asks for again.)
  void trim_idle_locked(std::size_t keep) {
    while (idle_bytes_ > keep && !idle_.empty()) {
      auto oldest = idle_.begin();
      for (auto it = idle_.begin(); it != idle_.end(); ++it)
        if (it->second.since < oldest->second.since) oldest = it;
      release_to_os(oldest->second.p, oldest->first);
      idle_bytes_ -= oldest->first;
      idle_.erase(oldest);
    }
  }

  std::mutex mutex_;
  bool enabled_ = true;
  double idle_share_ = kIdleShare;
  struct Idle {
    void* p;
    uint64_t since;  // release count when it became idle
  };
  std::multimap<std::size_t, Idle> idle_;
  uint64_t releases_ = 0;
  std::unordered_map<void*, std::size_t> live_;
  std::size_t idle_bytes_ = 0, live_bytes_ = 0;
  std::size_t most_live_ = 0;  // the most bytes ever live at once (never reset)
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

void reset_pool_peaks() { pool().reset_peaks(); }

void release_pooled_buffers() { pool().release_idle(); }

void keep_freed_memory() {
#if defined(__GLIBC__)
  const char* env = std::getenv("ROADFUSE_KEEP_FREED_MEMORY");
  if (env && std::strcmp(env, "0") == 0) return;  // glibc's defaults, for measurements
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, INT32_MAX);
#endif
}

}  // namespace roadfuse::nn
