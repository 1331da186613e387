#pragma once
// What this binary is and what it runs on, for the provenance records of a run
// (eval/provenance.h): version and git commit (baked in at build time, cmake/git_commit.cmake),
// compiler, the instruction sets the build compiled in and those the CPU has, CPU model and
// host name.
#include <string>
#include <vector>

namespace roadfuse::nn {

const char* version();     // "0.1.0" (CMake's project version)
// `git rev-parse HEAD` of the source tree when it was built, "<sha>-dirty" when tracked files
// differed from HEAD, "unknown" when the tree was no git checkout.
const char* git_commit();
std::string compiler();    // "GCC 12.2.0", "Clang 14.0.6"

// The instruction sets the kernels care about, by the names /proc/cpuinfo gives them: "fma",
// "avx2", "avx512f", "avx512_bf16" (AVX-512 BF16, the bf16 convs of nn/precision.h).
const std::vector<std::string>& kernel_isa_names();
// Those this build compiled in (-march flags: __FMA__, __AVX2__, __AVX512F__, __AVX512BF16__).
std::vector<std::string> compiled_isa();
// Those the CPU executes, asked of the CPU itself (CPUID through __builtin_cpu_supports); empty
// on a CPU other than x86.
std::vector<std::string> cpu_isa();
// Which kernels the stride-1 convs run on: "direct AVX-512" when compiled in (nn/conv_direct.h),
// else "tiled implicit GEMM" (whether the bf16 ones can run: nn::bf16_supported()); and Eigen's
// vector units (its GEMMs and the tiled kernels).
std::string conv_kernels();
std::string eigen_simd();  // Eigen::SimdInstructionSetsInUse(): "AVX512, FMA, AVX2, AVX, SSE, ..."

// The "model name" line of /proc/cpuinfo, "unknown" without one.
std::string cpu_model();
// gethostname(), "unknown" when it fails.
std::string host_name();

}  // namespace roadfuse::nn
