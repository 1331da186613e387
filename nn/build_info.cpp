#include "nn/build_info.h"

#include <unistd.h>

#include <Eigen/Core>
#include <fstream>

#include "nn/precision.h"
#include "roadfuse_git_commit.h"  // generated: ROADFUSE_VERSION, ROADFUSE_GIT_COMMIT

namespace roadfuse::nn {

const char* version() { return ROADFUSE_VERSION; }
const char* git_commit() { return ROADFUSE_GIT_COMMIT; }

std::string compiler() {
#if defined(__clang__)
  return "Clang " __clang_version__;
#elif defined(__GNUC__)
  return "GCC " __VERSION__;
#else
  return "unknown";
#endif
}

const std::vector<std::string>& kernel_isa_names() {
  static const std::vector<std::string> names = {"fma", "avx2", "avx512f", "avx512_bf16"};
  return names;
}

std::vector<std::string> compiled_isa() {
  std::vector<std::string> out;
#if defined(__FMA__)
  out.push_back("fma");
#endif
#if defined(__AVX2__)
  out.push_back("avx2");
#endif
#if defined(__AVX512F__)
  out.push_back("avx512f");
#endif
#if defined(__AVX512BF16__)
  out.push_back("avx512_bf16");
#endif
  return out;
}

std::vector<std::string> cpu_isa() {
  std::vector<std::string> out;
#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
  __builtin_cpu_init();
  if (__builtin_cpu_supports("fma")) out.push_back("fma");
  if (__builtin_cpu_supports("avx2")) out.push_back("avx2");
  if (__builtin_cpu_supports("avx512f")) out.push_back("avx512f");
  if (__builtin_cpu_supports("avx512bf16")) out.push_back("avx512_bf16");
#endif
  return out;
}

std::string conv_kernels() {
#if defined(__AVX512F__)
  return "direct AVX-512";
#else
  return "tiled implicit GEMM";
#endif
}

std::string eigen_simd() { return Eigen::SimdInstructionSetsInUse(); }

std::string cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("model name", 0) != 0) continue;
    const auto colon = line.find(':');
    if (colon == std::string::npos) continue;
    std::string name = line.substr(colon + 1);
    const auto first = name.find_first_not_of(" \t");
    return first == std::string::npos ? "unknown" : name.substr(first);
  }
  return "unknown";
}

std::string host_name() {
  char name[256] = {};
  if (::gethostname(name, sizeof name - 1) != 0 || name[0] == '\0') return "unknown";
  return name;
}

}  // namespace roadfuse::nn
