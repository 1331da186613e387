#pragma once
// The arithmetic of the convolutions: fp32 (the default) or bf16 mixed precision
// (train.precision, docs/CONFIG.md), as PyTorch's torch.autocast("cpu", dtype=torch.bfloat16)
// runs them: the stride-1 conv2d's forward, input gradient and weight gradient round their two
// operands to bf16 (round to nearest even) and accumulate the products in fp32 with AVX-512
// BF16's vdpbf16ps (nn/conv_direct.cpp). Their outputs, the master weights, the optimizer state,
// batch norm, the losses and every other op stay fp32. Unlike autocast, a conv's output stays
// fp32 (the next conv rounds it as its input; ReLU, max-pool and concat commute with the
// rounding, so only the bias add and batch norm see the unrounded sums). Convs the bf16 kernels
// do not cover run in fp32 whatever the setting: the 2x2 transposed convs (a GEMM), non-stride-1
// convs, the weight gradient of convs with fewer than 64 reduction rows (C*K*K, a first layer's
// 3-4 input channels) and an input gradient with padding > dilation*(K-1), the same split as the
// fp32 direct kernels.
//
// The setting is per thread and scoped: conv2d and conv2d_relu read it when they run, and their
// backward uses the precision their forward ran with.
#include <string>

// Defined when this build compiles the bf16 kernels (nn/conv_direct.cpp): it targets AVX-512 F,
// BF16, BW and VL, as -march=native on a Zen 4/5 or Sapphire Rapids does. The one definition of
// that condition, for the kernels and for bf16_supported().
#if defined(__AVX512F__) && defined(__AVX512BF16__) && defined(__AVX512BW__) && defined(__AVX512VL__)
#define ROADFUSE_BF16 1
#endif

namespace roadfuse::nn {

enum class Precision { fp32, bf16 };

// "fp32" or "bf16"; precision_from_name throws std::invalid_argument on another name.
const char* precision_name(Precision precision);
Precision precision_from_name(const std::string& name);

// True when this build has the bf16 kernels (compiled with AVX-512 BF16, as -march=native on a
// Zen 4/5 or Sapphire Rapids does) and the CPU it runs on executes them (checked at run time),
// and $ROADFUSE_DISABLE_BF16 is unset, empty or "0" (set, it stands for a CPU without them).
bool bf16_supported();
// Why not, naming what is missing; empty when bf16_supported().
std::string bf16_unsupported_reason();

// The calling thread's conv precision (fp32 unless a PrecisionGuard is alive).
Precision conv_precision();

// Sets the calling thread's conv precision for its lifetime. bf16 where !bf16_supported() throws
// std::runtime_error with bf16_unsupported_reason().
class PrecisionGuard {
 public:
  explicit PrecisionGuard(Precision precision);
  ~PrecisionGuard();
  PrecisionGuard(const PrecisionGuard&) = delete;
  PrecisionGuard& operator=(const PrecisionGuard&) = delete;

 private:
  Precision previous_;
};

}  // namespace roadfuse::nn
