#include "nn/lr_schedule.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>

#include <nlohmann/json.hpp>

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

namespace {

const nlohmann::json& key_of(const nlohmann::json& cfg, const std::string& key) {
  if (!cfg.is_object()) throw std::runtime_error("train: expected an object");
  auto it = cfg.find(key);
  if (it == cfg.end()) throw std::runtime_error("train." + key + ": missing");
  return *it;
}

double number_of(const nlohmann::json& cfg, const std::string& key) {
  const auto& v = key_of(cfg, key);
  if (!v.is_number()) throw std::runtime_error("train." + key + ": expected a number, got " + v.dump());
  return v.get<double>();
}

int int_of(const nlohmann::json& cfg, const std::string& key) {
  const auto& v = key_of(cfg, key);
  if (!v.is_number_integer())
    throw std::runtime_error("train." + key + ": expected an integer, got " + v.dump());
  return v.get<int>();
}

template <class F>
LrSchedule keyed(const std::string& key, F&& f) {
  try {
    return f();
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error("train." + key + ": " + e.what());
  }
}

}  // namespace

LrSchedule LrSchedule::from_config(const nlohmann::json& cfg) {
  const auto& kind_json = key_of(cfg, "schedule");
  if (!kind_json.is_string())
    throw std::runtime_error("train.schedule: expected a string, got " + kind_json.dump());
  const std::string kind = kind_json.get<std::string>();
  const double lr = number_of(cfg, "lr");
  if (kind == "constant") return keyed("lr", [&] { return constant(lr); });
  if (kind == "step") {
    const int step_size = int_of(cfg, "step_size");
    const double gamma = number_of(cfg, "gamma");
    return keyed("step_size", [&] { return step(lr, step_size, gamma); });
  }
  if (kind == "cosine") {
    const int epochs = int_of(cfg, "epochs");
    return keyed("epochs", [&] { return cosine(lr, epochs, 0.0); });
  }
  if (kind == "poly") {
    const int epochs = int_of(cfg, "epochs");
    const double power = number_of(cfg, "power");
    return keyed("power", [&] { return poly(lr, epochs, power); });
  }
  throw std::runtime_error(
      "train.schedule: expected \"constant\", \"step\", \"cosine\" or \"poly\", got \"" + kind + "\"");
}

}  // namespace roadfuse::nn
