#include "nn/threads.h"

#include <omp.h>

#include <Eigen/Core>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <thread>

namespace roadfuse::nn {

namespace {
int g_threads = 0;

int default_threads() {
  if (const char* env = std::getenv("ROADFUSE_THREADS"); env && *env) {
    char* end = nullptr;
    const long v = std::strtol(env, &end, 10);
    if (end == env || *end != '\0' || v < 0 || v > kMaxThreads)
      throw std::invalid_argument(std::string("ROADFUSE_THREADS: expected a thread count in 1..") +
                                  std::to_string(kMaxThreads) + " (0: all cores), got '" + env + "'");
    if (v > 0) return static_cast<int>(v);
    return static_cast<int>(v);
  }
  const unsigned hw = std::thread::hardware_concurrency();
  return hw ? static_cast<int>(hw) : 1;
}
}  // namespace

void set_num_threads(int n) {
  if (n < 0 || n > kMaxThreads)
    throw std::invalid_argument("threads: expected a thread count in 1.." + std::to_string(kMaxThreads) +
                                " (0: $ROADFUSE_THREADS or all cores), got " + std::to_string(n));
  g_threads = n > 0 ? n : default_threads();
  omp_set_num_threads(g_threads);
  omp_set_max_active_levels(1);  // never nest: 2 cores must not run 4 threads
  Eigen::setNbThreads(g_threads);
}

int num_threads() {
  if (g_threads == 0) set_num_threads(0);
  return g_threads;
}

int threads_for(int64_t work, int64_t min_work) { return work < min_work ? 1 : num_threads(); }

}  // namespace roadfuse::nn
