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
// Finite values no trained state can hold, by the tensor's name (the state_dict and optimizer
// names): "<...>.running_var" and "<...>.exp_avg_sq" (variances) below 0, "<...>.num_batches_tracked"
// (a counter) below 0 or not whole. The first such tensor (in order) as "'name' holds -1 at
// index 3 (a variance is never negative)"; "" when there is none.
std::string first_impossible_value(const std::map<std::string, Tensor>& tensors);

// The same for the gradients of `params` (parameters without a gradient skipped).
std::string first_non_finite_gradient(const NamedTensors& params);

}  // namespace roadfuse::nn
