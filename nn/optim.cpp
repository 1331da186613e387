#include "nn/optim.h"
#include "nn/threads.h"

#include <cmath>
#include <set>
#include <stdexcept>
#include <utility>

#include <nlohmann/json.hpp>

#include "nn/autograd.h"

// The updates round exactly where torch's CPU kernels round: every multiply and add is its own
// float operation, except `add_(x, alpha)`, which torch computes as one fused multiply-add. So the
// compiler must not contract a * b + c into an FMA on its own in this file.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("fp-contract=off")
#elif defined(__clang__)
#pragma clang fp contract(off)
#endif

namespace roadfuse::nn {

namespace {

// torch's vectorized `a.add_(b, alpha)` is fmadd(b, alpha, a): one rounding.
inline float add_scaled(float a, float alpha, float b) { return std::fma(b, alpha, a); }

void require(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument(what);
}

std::string num(double v) {
  nlohmann::json j = v;
  return j.dump();
}

}  // namespace

// --- Optimizer ---

Optimizer::Optimizer(NamedTensors params) : params_(std::move(params)), state_(params_.size()) {
  std::set<std::string> names;
  std::set<const TensorImpl*> tensors;
  for (const auto& [name, t] : params_) {
    require(!name.empty(), "optimizer: a parameter has an empty name");
    require(t.defined(), "optimizer: parameter '" + name + "' is an undefined tensor");
    require(names.insert(name).second, "optimizer: parameter name '" + name + "' appears twice");
    require(tensors.insert(t.impl()).second,
            "optimizer: parameter '" + name + "' is the same tensor as an earlier parameter");
  }
}

void Optimizer::step() {
  NoGradGuard no_grad;
  for (std::size_t i = 0; i < params_.size(); ++i) {
    if (!params_[i].second.has_grad()) continue;  // as torch: no gradient, no update
    update(i, state_[i]);
  }
  ++steps_;
}

void Optimizer::zero_grad() {
  for (auto& [name, t] : params_) t.zero_grad();
}

void Optimizer::set_lr(double lr) {
  require(std::isfinite(lr) && lr >= 0.0, "optimizer: invalid learning rate " + num(lr));
  lr_ = lr;
}

void Optimizer::set_steps(int64_t steps) {
  require(steps >= 0, "optimizer: negative step count " + std::to_string(steps));
  steps_ = steps;
}

NamedTensors Optimizer::state() const {
  NamedTensors out;
  const auto fields = state_fields();
  for (std::size_t i = 0; i < params_.size(); ++i)
    for (const auto& field : fields) {
      auto it = state_[i].find(field);
      if (it != state_[i].end()) out.emplace_back(params_[i].first + "." + field, it->second.clone());
    }
  return out;
}

void Optimizer::check_state(const std::map<std::string, Tensor>& state) const {
  std::map<std::string, std::size_t> index_of;
  for (std::size_t i = 0; i < params_.size(); ++i) index_of.emplace(params_[i].first, i);
  const auto fields = state_fields();
  const std::set<std::string> known(fields.begin(), fields.end());
  std::map<std::size_t, std::set<std::string>> present;
  const std::string who = kind() + " optimizer state";
  for (const auto& [key, t] : state) {
    const auto dot = key.rfind('.');
    if (dot == std::string::npos || dot == 0)
      throw std::runtime_error(who + ": key '" + key + "': expected '<parameter>.<field>'");
    const std::string param = key.substr(0, dot), field = key.substr(dot + 1);
    auto it = index_of.find(param);
    if (it == index_of.end())
      throw std::runtime_error(who + ": key '" + key + "': no parameter named '" + param + "'");
    if (!known.count(field))
      throw std::runtime_error(who + ": key '" + key + "': unknown field '" + field + "'");
    if (!t.defined()) throw std::runtime_error(who + ": key '" + key + "': undefined tensor");
    const Tensor& p = params_[it->second].second;
    if (field == "step") {
      if (t.rank() != 0)
        throw std::runtime_error(who + ": key '" + key + "': expected shape [], got " +
                                 shape_str(t.shape()));
      const float s = t.item();
      if (!(s >= 1.0f) || s != std::floor(s))
        throw std::runtime_error(who + ": key '" + key + "': expected a positive whole step, got " +
                                 num(s));
    } else if (t.shape() != p.shape()) {
      throw std::runtime_error(who + ": key '" + key + "': expected shape " + shape_str(p.shape()) +
                               " (the parameter's), got " + shape_str(t.shape()));
    }
    present[it->second].insert(field);
  }
  for (const auto& [i, have] : present)
    for (const auto& field : fields)
      if (!have.count(field))
        throw std::runtime_error(who + ": parameter '" + params_[i].first + "' lacks field '" +
                                 field + "'");
}

void Optimizer::load_state(const std::map<std::string, Tensor>& state) {
  check_state(state);
  for (std::size_t i = 0; i < params_.size(); ++i) {
    state_[i].clear();
    for (const auto& field : state_fields()) {
      auto it = state.find(params_[i].first + "." + field);
      if (it != state.end()) state_[i][field] = it->second.clone();
    }
  }
}

// --- SGD ---

SGD::SGD(NamedTensors params, SgdOptions options)
    : Optimizer(std::move(params)), options_(options) {
  set_lr(options.lr);
  require(std::isfinite(options.momentum) && options.momentum >= 0.0,
          "sgd: invalid momentum " + num(options.momentum));
  require(std::isfinite(options.dampening), "sgd: invalid dampening " + num(options.dampening));
  require(std::isfinite(options.weight_decay) && options.weight_decay >= 0.0,
          "sgd: invalid weight_decay " + num(options.weight_decay));
  require(!options.nesterov || (options.momentum > 0.0 && options.dampening == 0.0),
          "sgd: nesterov momentum requires a momentum > 0 and zero dampening");
}

nlohmann::json SGD::hyperparameters() const {
  return {{"lr", lr_},
          {"momentum", options_.momentum},
          {"dampening", options_.dampening},
          {"weight_decay", options_.weight_decay},
          {"nesterov", options_.nesterov}};
}

std::vector<std::string> SGD::state_fields() const {
  if (options_.momentum == 0.0) return {};
  return {"momentum_buffer"};
}

void SGD::update(std::size_t index, std::map<std::string, Tensor>& fields) {
  Tensor param = params()[index].second;
  const int64_t n = param.numel();
  float* p = param.data();
  const float* g = std::as_const(param).grad();
  const float wd = static_cast<float>(options_.weight_decay);
  const float momentum = static_cast<float>(options_.momentum);
  const float one_minus_dampening = static_cast<float>(1.0 - options_.dampening);
  const float neg_lr = static_cast<float>(-lr_);
  float* buf = nullptr;
  bool first = false;
  if (options_.momentum != 0.0) {
    auto it = fields.find("momentum_buffer");
    first = it == fields.end();
    if (first) it = fields.emplace("momentum_buffer", Tensor::empty(param.shape())).first;
    buf = it->second.data();
  }
  for (int64_t i = 0; i < n; ++i) {
    float d = options_.weight_decay != 0.0 ? add_scaled(g[i], wd, p[i]) : g[i];
    if (buf) {
      // torch: the first step initialises the buffer with the gradient itself (no dampening).
      buf[i] = first ? d : add_scaled(buf[i] * momentum, one_minus_dampening, d);
      d = options_.nesterov ? add_scaled(d, momentum, buf[i]) : buf[i];
    }
    p[i] = add_scaled(p[i], neg_lr, d);
  }
}

// --- Adam / AdamW ---

Adam::Adam(NamedTensors params, AdamOptions options) : Adam(std::move(params), options, false) {}

Adam::Adam(NamedTensors params, AdamOptions options, bool decoupled_weight_decay)
    : Optimizer(std::move(params)), options_(options), decoupled_(decoupled_weight_decay) {
  set_lr(options.lr);
  const std::string who = decoupled_ ? "adamw" : "adam";
  require(options.beta1 >= 0.0 && options.beta1 < 1.0, who + ": invalid beta1 " + num(options.beta1));
  require(options.beta2 >= 0.0 && options.beta2 < 1.0, who + ": invalid beta2 " + num(options.beta2));
  require(std::isfinite(options.eps) && options.eps >= 0.0, who + ": invalid eps " + num(options.eps));
  require(std::isfinite(options.weight_decay) && options.weight_decay >= 0.0,
          who + ": invalid weight_decay " + num(options.weight_decay));
}

nlohmann::json Adam::hyperparameters() const {
  return {{"lr", lr_},
          {"betas", {options_.beta1, options_.beta2}},
          {"eps", options_.eps},
          {"weight_decay", options_.weight_decay}};
}

std::vector<std::string> Adam::state_fields() const { return {"step", "exp_avg", "exp_avg_sq"}; }

void Adam::update(std::size_t index, std::map<std::string, Tensor>& fields) {
  Tensor param = params()[index].second;
  if (fields.empty()) {
    fields["step"] = Tensor::scalar(0.0f);
    fields["exp_avg"] = Tensor::zeros(param.shape());
    fields["exp_avg_sq"] = Tensor::zeros(param.shape());
  }
  Tensor& step_t = fields["step"];
  step_t.data()[0] += 1.0f;  // torch keeps the step as a float32 tensor
  const int64_t n = param.numel();
  float* p = param.data();
  const float* g = std::as_const(param).grad();
  float* m = fields["exp_avg"].data();
  float* v = fields["exp_avg_sq"].data();

  // Bias corrections in double, like torch's Python-float arithmetic on step.item().
  const double step = static_cast<double>(step_t.item());
  const double bias_correction1 = 1.0 - std::pow(options_.beta1, step);
  const double bias_correction2 = 1.0 - std::pow(options_.beta2, step);
  const float neg_step_size = static_cast<float>(-(lr_ / bias_correction1));
  const float bias_correction2_sqrt = static_cast<float>(std::sqrt(bias_correction2));
  const float eps = static_cast<float>(options_.eps);
  const float beta1 = static_cast<float>(options_.beta1);
  const float beta2 = static_cast<float>(options_.beta2);
  const float one_minus_beta1 = static_cast<float>(1.0 - options_.beta1);
  const float one_minus_beta2 = static_cast<float>(1.0 - options_.beta2);
  const bool l2 = !decoupled_ && options_.weight_decay != 0.0;
  const float wd = static_cast<float>(options_.weight_decay);
  const float decay_factor = static_cast<float>(1.0 - lr_ * options_.weight_decay);
  const bool decoupled = decoupled_;
  // Each element's arithmetic is independent of the others, so splitting the loop over threads
  // changes no bit.
#pragma omp parallel for schedule(static) if (threads_for(n, kParallelElements) > 1)
  for (int64_t i = 0; i < n; ++i) {
    if (decoupled) p[i] = p[i] * decay_factor;             // param.mul_(1 - lr * wd)
    const float gi = l2 ? add_scaled(g[i], wd, p[i]) : g[i];  // grad.add(param, alpha=wd)
    m[i] = add_scaled(m[i] * beta1, one_minus_beta1, gi);    // exp_avg.mul_(b1).add_(g, 1 - b1)
    v[i] = v[i] * beta2 + one_minus_beta2 * gi * gi;         // .mul_(b2).addcmul_(g, g, 1 - b2)
    const float denom = std::sqrt(v[i]) / bias_correction2_sqrt + eps;
    p[i] = p[i] + neg_step_size * m[i] / denom;              // param.addcdiv_(m, denom, -step_size)
  }
}

// --- from options ---

std::unique_ptr<Optimizer> make_optimizer(const OptimizerOptions& options, NamedTensors params) {
  if (options.kind == "sgd") {
    SgdOptions o;
    o.lr = options.lr;
    o.weight_decay = options.weight_decay;
    o.momentum = options.momentum;
    o.nesterov = options.nesterov;
    return std::make_unique<SGD>(std::move(params), o);
  }
  if (options.kind == "adam" || options.kind == "adamw") {
    AdamOptions o;
    o.lr = options.lr;
    o.weight_decay = options.weight_decay;
    o.eps = options.eps;
    o.beta1 = options.beta1;
    o.beta2 = options.beta2;
    if (options.kind == "adam") return std::make_unique<Adam>(std::move(params), o);
    return std::make_unique<AdamW>(std::move(params), o);
  }
  throw std::invalid_argument("unknown optimizer \"" + options.kind +
                              "\" (expected \"adam\", \"adamw\" or \"sgd\")");
}

}  // namespace roadfuse::nn
