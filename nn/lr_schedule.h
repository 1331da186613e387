#pragma once
// Learning-rate schedules as pure functions of the epoch, with PyTorch's closed forms:
//   constant  lr
//   step      lr * gamma^floor(epoch / step_size)                                 (StepLR)
//   cosine    eta_min + (lr - eta_min) * (1 + cos(pi * epoch / t_max)) / 2        (CosineAnnealingLR)
//   poly      lr * (1 - min(epoch, total_iters) / total_iters)^power              (PolynomialLR)
// Epochs count from 0, the epoch before any decay, as torch's last_epoch.
#include <string>

#include <nlohmann/json_fwd.hpp>

namespace roadfuse::nn {

class LrSchedule {
 public:
  enum class Kind { constant, step, cosine, poly };

  static LrSchedule constant(double base_lr);
  static LrSchedule step(double base_lr, int step_size, double gamma);
  static LrSchedule cosine(double base_lr, int t_max, double eta_min = 0.0);
  static LrSchedule poly(double base_lr, int total_iters, double power);

  // From a resolved config's "train" section: schedule, lr, step_size, gamma, power; the cosine
  // and poly horizons are train.epochs (eta_min 0). Errors name the key ("train.schedule").
  static LrSchedule from_config(const nlohmann::json& train_config);

  // The learning rate of epoch `epoch` (>= 0; throws std::invalid_argument if negative).
  double lr_at(int epoch) const;

  Kind kind() const { return kind_; }
  std::string name() const;  // "constant", "step", "cosine", "poly"
  double base_lr() const { return base_lr_; }

 private:
  LrSchedule(Kind kind, double base_lr) : kind_(kind), base_lr_(base_lr) {}
  Kind kind_;
  double base_lr_;
  int period_ = 1;       // step_size, t_max or total_iters
  double factor_ = 1.0;  // gamma, eta_min or power
};

}  // namespace roadfuse::nn
