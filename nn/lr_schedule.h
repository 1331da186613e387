#pragma once
// Learning-rate schedules as pure functions of the epoch, with PyTorch's closed forms:
//   constant  lr
//   step      lr * gamma^floor(epoch / step_size)                                 (StepLR)
//   cosine    eta_min + (lr - eta_min) * (1 + cos(pi * epoch / t_max)) / 2        (CosineAnnealingLR)
//   poly      lr * (1 - min(epoch, total_iters) / total_iters)^power              (PolynomialLR)
// Epochs count from 0, the epoch before any decay, as torch's last_epoch.
#include <string>

namespace roadfuse::nn {

// The schedule of a run config's train section (train.schedule, step_size, gamma, power); the
// base rate is train.lr and the cosine and poly horizons are train.epochs (eta_min 0).
struct ScheduleOptions {
  std::string kind = "constant";  // "constant", "step", "cosine" or "poly"
  int step_size = 20;             // step
  double gamma = 0.1;             // step
  double power = 0.9;             // poly
};

class LrSchedule {
 public:
  enum class Kind { constant, step, cosine, poly };

  static LrSchedule constant(double base_lr);
  static LrSchedule step(double base_lr, int step_size, double gamma);
  static LrSchedule cosine(double base_lr, int t_max, double eta_min = 0.0);
  static LrSchedule poly(double base_lr, int total_iters, double power);

  // The schedule `options.kind` names over `epochs` epochs from `base_lr`. Throws
  // std::invalid_argument on an unknown kind or a parameter out of range.
  static LrSchedule from_options(const ScheduleOptions& options, double base_lr, int epochs);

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
