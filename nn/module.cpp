#include "nn/module.h"

#include <set>
#include <stdexcept>

namespace roadfuse::nn {

void Module::collect(const std::string& prefix, NamedTensors& out, bool params) const {
  for (const auto& [name, t] : params ? params_ : buffers_) out.emplace_back(prefix + name, t);
  for (const auto& [name, child] : children_) child->collect(prefix + name + ".", out, params);
}

NamedTensors Module::named_parameters() const {
  NamedTensors out;
  collect("", out, true);
  return out;
}

NamedTensors Module::named_buffers() const {
  NamedTensors out;
  collect("", out, false);
  return out;
}

std::vector<Tensor> Module::parameters() const {
  std::vector<Tensor> out;
  for (auto& [name, t] : named_parameters()) out.push_back(t);
  return out;
}

int64_t Module::parameter_count() const {
  int64_t n = 0;
  for (auto& [name, t] : named_parameters()) n += t.numel();
  return n;
}

std::map<std::string, Tensor> Module::state_dict() const {
  std::map<std::string, Tensor> out;
  for (auto& [name, t] : named_parameters()) out.emplace(name, t);
  for (auto& [name, t] : named_buffers()) out.emplace(name, t);
  return out;
}

void Module::load_state_dict(const std::map<std::string, Tensor>& state) {
  auto mine = state_dict();
  std::string problems;
  for (auto& [name, t] : mine) {
    auto it = state.find(name);
    if (it == state.end()) {
      problems += "\n  missing: " + name + " " + shape_str(t.shape());
    } else if (it->second.shape() != t.shape()) {
      problems += "\n  shape mismatch: " + name + " is " + shape_str(t.shape()) + ", file has " +
                  shape_str(it->second.shape());
    }
  }
  for (auto& [name, t] : state)
    if (!mine.count(name)) problems += "\n  unexpected: " + name + " " + shape_str(t.shape());
  if (!problems.empty())
    throw std::runtime_error("state_dict does not match the model:" + problems);
  for (auto& [name, t] : mine) t.copy_from(state.at(name));
}

void Module::train(bool on) {
  training_ = on;
  for (auto& [name, child] : children_) child->train(on);
}

void Module::zero_grad() {
  for (auto& [name, t] : named_parameters()) t.zero_grad();
}

Tensor Module::register_parameter(const std::string& name, Tensor t) {
  t.set_requires_grad(true);
  params_.emplace_back(name, t);
  return t;
}

Tensor Module::register_buffer(const std::string& name, Tensor t) {
  buffers_.emplace_back(name, t);
  return t;
}

}  // namespace roadfuse::nn
