#include "nn/lr_schedule.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>


namespace roadfuse::nn {

namespace {

void check_lr(double lr) {
  if (!std::isfinite(lr) || lr < 0.0)
    throw std::invalid_argument("lr schedule: invalid base learning rate " + std::to_string(lr));
}

void check_period(int period, const char* what) {
  if (period <= 0)
    throw std::invalid_argument(std::string("lr schedule: ") + what + " must be > 0, got " +
                                std::to_string(period));
}

}  // namespace

LrSchedule LrSchedule::constant(double base_lr) {
  check_lr(base_lr);
  return LrSchedule(Kind::constant, base_lr);
}

LrSchedule LrSchedule::step(double base_lr, int step_size, double gamma) {
  check_lr(base_lr);
  check_period(step_size, "step_size");
  if (!std::isfinite(gamma) || gamma < 0.0)
    throw std::invalid_argument("lr schedule: invalid gamma " + std::to_string(gamma));
  LrSchedule s(Kind::step, base_lr);
  s.period_ = step_size;
  s.factor_ = gamma;
  return s;
}

LrSchedule LrSchedule::cosine(double base_lr, int t_max, double eta_min) {
  check_lr(base_lr);
  check_period(t_max, "t_max");
  if (!std::isfinite(eta_min) || eta_min < 0.0)
    throw std::invalid_argument("lr schedule: invalid eta_min " + std::to_string(eta_min));
  LrSchedule s(Kind::cosine, base_lr);
  s.period_ = t_max;
  s.factor_ = eta_min;
  return s;
}

LrSchedule LrSchedule::poly(double base_lr, int total_iters, double power) {
  check_lr(base_lr);
  check_period(total_iters, "total_iters");
  if (!std::isfinite(power) || power < 0.0)
    throw std::invalid_argument("lr schedule: invalid power " + std::to_string(power));
  LrSchedule s(Kind::poly, base_lr);
  s.period_ = total_iters;
  s.factor_ = power;
  return s;
}

double LrSchedule::lr_at(int epoch) const {
  if (epoch < 0) throw std::invalid_argument("lr schedule: negative epoch " + std::to_string(epoch));
  switch (kind_) {
    case Kind::constant:
      return base_lr_;
    case Kind::step:
      return base_lr_ * std::pow(factor_, epoch / period_);
    case Kind::cosine:
      return factor_ + (base_lr_ - factor_) *
                           (1.0 + std::cos(std::numbers::pi * epoch / period_)) / 2.0;
    case Kind::poly: {
      const double progress = static_cast<double>(std::min(epoch, period_)) / period_;
      return base_lr_ * std::pow(1.0 - progress, factor_);
    }
  }
  return base_lr_;
}

std::string LrSchedule::name() const {
  switch (kind_) {
    case Kind::constant: return "constant";
    case Kind::step: return "step";
    case Kind::cosine: return "cosine";
    case Kind::poly: return "poly";
  }
  return "?";
}

LrSchedule LrSchedule::from_options(const ScheduleOptions& options, double base_lr, int epochs) {
  if (options.kind == "constant") return constant(base_lr);
  if (options.kind == "step") return step(base_lr, options.step_size, options.gamma);
  if (options.kind == "cosine") return cosine(base_lr, epochs, 0.0);
  if (options.kind == "poly") return poly(base_lr, epochs, options.power);
  throw std::invalid_argument("unknown schedule \"" + options.kind +
                              "\" (expected \"constant\", \"step\", \"cosine\" or \"poly\")");
}

}  // namespace roadfuse::nn
