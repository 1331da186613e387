#include "nn/allocator.h"

#include <sys/mman.h>

#include <cstdlib>
#include <new>

namespace roadfuse::nn {

namespace {
constexpr std::size_t kAlign = 64;
constexpr std::size_t kHugePage = std::size_t{2} << 20;
}  // namespace

float* alloc_floats(std::size_t n) {
  if (n == 0) return nullptr;
  std::size_t bytes = n * sizeof(float);
  // Large buffers go on 2 MiB boundaries so the kernel can back them with huge pages:
  // first-touch page faults on 4 KiB pages are very slow on the VMs we run on.
  const bool huge = bytes >= kHugePage;
  const std::size_t align = huge ? kHugePage : kAlign;
  bytes = (bytes + align - 1) / align * align;
  void* p = std::aligned_alloc(align, bytes);
  if (!p) throw std::bad_alloc();
  if (huge) madvise(p, bytes, MADV_HUGEPAGE);
  return static_cast<float*>(p);
}

void free_floats(float* p, std::size_t) noexcept { std::free(p); }

}  // namespace roadfuse::nn
