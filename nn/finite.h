#pragma once
// Finding NaN and infinite values: the trainer stops on them (weights, gradients, BatchNorm
// statistics) and checkpoints holding them are neither written nor loaded.
#include <cstdint>
#include <map>
#include <string>

#include "nn/module.h"

namespace roadfuse::nn {

// "" when all n values are finite, else the first bad one, e.g. "NaN at index 12", "-inf at index 0".
std::string non_finite_value(const float* data, int64_t n);

// The first tensor (in order; undefined ones skipped) holding a NaN or infinite value, described
// as "'name' holds NaN at index 12"; "" when every value is finite.
std::string first_non_finite(const NamedTensors& tensors);
std::string first_non_finite(const std::map<std::string, Tensor>& tensors);
// The same for the gradients of `params` (parameters without a gradient skipped).
std::string first_non_finite_gradient(const NamedTensors& params);

}  // namespace roadfuse::nn
