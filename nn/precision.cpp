#include "nn/precision.h"

#include <cstdlib>
#include <stdexcept>

namespace roadfuse::nn {

namespace {
thread_local Precision g_precision = Precision::fp32;
}  // namespace

const char* precision_name(Precision precision) {
  return precision == Precision::bf16 ? "bf16" : "fp32";
}

Precision precision_from_name(const std::string& name) {
  if (name == "fp32") return Precision::fp32;
  if (name == "bf16") return Precision::bf16;
  throw std::invalid_argument("precision: \"" + name + "\" is none of \"fp32\", \"bf16\"");
}

std::string bf16_unsupported_reason() {
  const char* off = std::getenv("ROADFUSE_DISABLE_BF16");
  if (off && *off && std::string(off) != "0")
    return "the bf16 kernels are switched off by $ROADFUSE_DISABLE_BF16: use train.precision "
           "\"fp32\", or unset it";
#if defined(ROADFUSE_BF16)
#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
  if (!__builtin_cpu_supports("avx512bf16"))
    return "this CPU has no AVX-512 BF16 (vdpbf16ps), which the bf16 kernels need: use "
           "train.precision \"fp32\", or a Zen 4/5, Cooper Lake or Sapphire Rapids CPU";
#endif
  return "";
#else
  return "this roadfuse was built without AVX-512 BF16 (the bf16 kernels need vdpbf16ps; build "
         "with -DROADFUSE_NATIVE=ON on a Zen 4/5, Cooper Lake or Sapphire Rapids CPU): use "
         "train.precision \"fp32\"";
#endif
}

bool bf16_supported() { return bf16_unsupported_reason().empty(); }

Precision conv_precision() { return g_precision; }

PrecisionGuard::PrecisionGuard(Precision precision) : previous_(g_precision) {
  if (precision == Precision::bf16 && !bf16_supported())
    throw std::runtime_error("bf16: " + bf16_unsupported_reason());
  g_precision = precision;
}

PrecisionGuard::~PrecisionGuard() { g_precision = previous_; }

}  // namespace roadfuse::nn
