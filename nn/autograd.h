#pragma once
// The define-by-run tape.
//
// An op whose inputs require grad (while grad mode is on) marks its output as requiring grad
// and records a backward closure on the thread's tape. backward(root) seeds d(root) = 1 and runs
// the closures in reverse order. Each closure reads its output's gradient and *adds* into its
// inputs' gradients, so a tensor used twice (a skip connection feeding two decoders) just works.
// After backward the tape is cleared, which frees every saved activation it held.
#include <cstddef>
#include <functional>
#include <initializer_list>

#include "nn/tensor.h"

namespace roadfuse::nn {

namespace autograd {

// True when grad mode is on and any input requires grad.
bool should_record(std::initializer_list<const Tensor*> inputs);
bool should_record(const std::vector<Tensor>& inputs);
// Appends a backward closure. The closure is skipped when `output` has received no gradient.
void record(const Tensor& output, std::function<void()> backward);
// Seeds d(root)/d(root) = 1 (root must have one element) and runs the tape in reverse.
void backward(const Tensor& root);
// Drops the recorded tape without running it (for example after a forward-only evaluation).
void clear_tape();
std::size_t tape_size();
bool grad_enabled();

}  // namespace autograd

// Turns recording off for its lifetime (inference, optimizer steps, metric computation).
class NoGradGuard {
 public:
  NoGradGuard();
  ~NoGradGuard();
  NoGradGuard(const NoGradGuard&) = delete;
  NoGradGuard& operator=(const NoGradGuard&) = delete;

 private:
  bool previous_;
};

}  // namespace roadfuse::nn
