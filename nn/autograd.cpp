#include "nn/autograd.h"

#include <stdexcept>
#include <vector>

namespace roadfuse::nn {

namespace {

struct TapeEntry {
  std::shared_ptr<TensorImpl> output;
  std::function<void()> backward;
};

thread_local std::vector<TapeEntry> g_tape;
thread_local bool g_grad_enabled = true;

}  // namespace

namespace autograd {

bool grad_enabled() { return g_grad_enabled; }

bool should_record(std::initializer_list<const Tensor*> inputs) {
  if (!g_grad_enabled) return false;
  for (const Tensor* t : inputs)
    if (t && t->defined() && t->requires_grad()) return true;
  return false;
}

bool should_record(const std::vector<Tensor>& inputs) {
  if (!g_grad_enabled) return false;
  for (const Tensor& t : inputs)
    if (t.defined() && t.requires_grad()) return true;
  return false;
}

void record(const Tensor& output, std::function<void()> backward) {
  output.impl()->requires_grad = true;
  g_tape.push_back({output.impl_ptr(), std::move(backward)});
}

void backward(const Tensor& root) {
  if (!root.defined()) throw std::invalid_argument("backward: undefined tensor");
  if (root.numel() != 1)
    throw std::invalid_argument("backward: root must have one element, got shape " +
                                shape_str(root.shape()));
  if (!root.requires_grad())
    throw std::invalid_argument("backward: root does not require grad (nothing was recorded)");
  Tensor r = root;
  r.grad()[0] += 1.0f;
  // Move the tape out first: a closure must never see entries appended during backward.
  std::vector<TapeEntry> tape;
  tape.swap(g_tape);
  for (auto it = tape.rbegin(); it != tape.rend(); ++it) {
    if (!it->output->grad.empty()) it->backward();
    it->backward = nullptr;  // frees the saved activations as soon as they are used
    it->output.reset();
  }
}

void clear_tape() { g_tape.clear(); }

std::size_t tape_size() { return g_tape.size(); }

}  // namespace autograd

NoGradGuard::NoGradGuard() : previous_(g_grad_enabled) { g_grad_enabled = false; }
NoGradGuard::~NoGradGuard() { g_grad_enabled = previous_; }

}  // namespace roadfuse::nn
