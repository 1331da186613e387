#pragma once
// Optimizers with PyTorch 1.13's exact single-tensor updates (torch.optim.SGD, Adam, AdamW).
//
// An optimizer holds (name, parameter) pairs as returned by Module::named_parameters() and
// updates each parameter in place from its .grad. A parameter without a gradient is skipped
// (its state and per-parameter step stay untouched), as in PyTorch. Arithmetic is float32 like
// torch's CPU kernels; scalar coefficients (1 - beta, bias corrections) are computed in double,
// as torch computes them with Python floats, then rounded to float where torch rounds them.
//
// state() / load_state() export and import everything a bit-exact resume needs. Keys are
// "<param name>.<field>" with torch's field names: "momentum_buffer" (SGD), "exp_avg",
// "exp_avg_sq" and "step" (Adam/AdamW; step is a float32 scalar as in torch 1.13).
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "nn/module.h"
#include "nn/tensor.h"

namespace roadfuse::nn {

class Optimizer {
 public:
  // Throws std::invalid_argument on an empty name, a duplicated name or the same tensor twice.
  explicit Optimizer(NamedTensors params);
  virtual ~Optimizer() = default;
  Optimizer(const Optimizer&) = delete;
  Optimizer& operator=(const Optimizer&) = delete;

  // One update of every parameter that has a gradient; counts one step.
  void step();
  // Drops the gradients (torch's zero_grad(set_to_none=True)).
  void zero_grad();

  double lr() const { return lr_; }
  void set_lr(double lr);

  // Number of step() calls so far (saved in checkpoint metadata; not used by the update).
  int64_t steps() const { return steps_; }
  void set_steps(int64_t steps);

  // "sgd", "adam" or "adamw".
  virtual std::string kind() const = 0;
  // The hyperparameters, e.g. {"lr":..., "momentum":...}, for checkpoint metadata.
  virtual nlohmann::json hyperparameters() const = 0;

  // Per-parameter state as named tensors (copies, safe to keep).
  NamedTensors state() const;
  // Throws std::runtime_error naming the key if `state` does not fit these parameters: an
  // unknown parameter or field, a shape mismatch, or an incomplete set of fields for a parameter.
  // A parameter absent from `state` has not been stepped yet. Changes nothing.
  void check_state(const std::map<std::string, Tensor>& state) const;
  // check_state, then replaces the whole state (parameters absent from `state` are reset).
  void load_state(const std::map<std::string, Tensor>& state);

  const NamedTensors& params() const { return params_; }

 protected:
  // The fields every stepped parameter has, in export order.
  virtual std::vector<std::string> state_fields() const = 0;
  // Updates params_[index] from its gradient; `fields` holds that parameter's state tensors
  // (empty before its first step; created by the subclass on first use).
  virtual void update(std::size_t index, std::map<std::string, Tensor>& fields) = 0;

  double lr_ = 0.0;

 private:
  NamedTensors params_;
  std::vector<std::map<std::string, Tensor>> state_;  // one entry per parameter
  int64_t steps_ = 0;
};

struct SgdOptions {
  double lr = 0.01;
  double momentum = 0.0;
  double dampening = 0.0;
  double weight_decay = 0.0;
  bool nesterov = false;
};

// torch.optim.SGD: g += wd * p; buf = g on the first step, else buf = momentum * buf +
// (1 - dampening) * g; g = nesterov ? g + momentum * buf : buf; p -= lr * g.
class SGD : public Optimizer {
 public:
  SGD(NamedTensors params, SgdOptions options);
  std::string kind() const override { return "sgd"; }
  nlohmann::json hyperparameters() const override;
  const SgdOptions& options() const { return options_; }

 protected:
  std::vector<std::string> state_fields() const override;
  void update(std::size_t index, std::map<std::string, Tensor>& fields) override;

 private:
  SgdOptions options_;
};

struct AdamOptions {
  double lr = 1e-3;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double eps = 1e-8;
  double weight_decay = 0.0;  // note: torch's AdamW defaults to 0.01; set it explicitly
};

// torch.optim.Adam (amsgrad off): g += wd * p (L2); m = beta1 * m + (1 - beta1) * g;
// v = beta2 * v + (1 - beta2) * g * g; p -= (lr / bc1) * m / (sqrt(v) / sqrt(bc2) + eps),
// bc_i = 1 - beta_i^step.
class Adam : public Optimizer {
 public:
  Adam(NamedTensors params, AdamOptions options);
  std::string kind() const override { return decoupled_ ? "adamw" : "adam"; }
  nlohmann::json hyperparameters() const override;
  const AdamOptions& options() const { return options_; }

 protected:
  Adam(NamedTensors params, AdamOptions options, bool decoupled_weight_decay);
  std::vector<std::string> state_fields() const override;
  void update(std::size_t index, std::map<std::string, Tensor>& fields) override;

 private:
  AdamOptions options_;
  bool decoupled_ = false;
};

// torch.optim.AdamW: as Adam but the decay is decoupled, p *= 1 - lr * wd, before the moments.
class AdamW : public Adam {
 public:
  AdamW(NamedTensors params, AdamOptions options) : Adam(std::move(params), options, true) {}
};

// The optimizer of a run config's train section (train.optimizer, lr, weight_decay, momentum,
// nesterov, betas, eps); the defaults are the schema's (docs/CONFIG.md), the thesis' Adam.
struct OptimizerOptions {
  std::string kind = "adam";  // "adam", "adamw" or "sgd"
  double lr = 1e-4;
  double weight_decay = 0.0;
  double momentum = 0.9;      // sgd
  bool nesterov = false;      // sgd
  double beta1 = 0.9, beta2 = 0.999, eps = 1e-8;  // adam, adamw
};

// Builds the optimizer `options.kind` names. Throws std::invalid_argument on an unknown kind or a
// hyperparameter the optimizer refuses.
std::unique_ptr<Optimizer> make_optimizer(const OptimizerOptions& options, NamedTensors params);

}  // namespace roadfuse::nn
