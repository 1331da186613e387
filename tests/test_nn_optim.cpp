#include <catch2/catch.hpp>

#include <cmath>
#include <cstring>
#include <functional>
#include <map>
#include <numbers>
#include <vector>

#include <nlohmann/json.hpp>

#include "nn/lr_schedule.h"
#include "nn/optim.h"

using namespace roadfuse::nn;

namespace {

const std::vector<float> kStart = {0.5f, -1.25f, 2.0f, 0.03f, -0.7f, 1.5f};
const std::vector<float> kGrad = {0.2f, -0.4f, 1.5f, -0.01f, 0.33f, -2.5f};

Tensor make_param(const std::vector<float>& values = kStart) {
  return Tensor::from_vector({2, 3}, values, true);
}

void set_grad(Tensor& p, const std::vector<float>& g) {
  std::copy(g.begin(), g.end(), p.grad());
}

// Steps `opt` `steps` times with the constant gradient kGrad (times `growth`^s at step s);
// returns the parameter values.
std::vector<float> run(Optimizer& opt, Tensor& p, int steps, float growth = 1.0f) {
  float factor = 1.0f;
  for (int s = 0; s < steps; ++s) {
    opt.zero_grad();
    std::vector<float> g = kGrad;
    for (float& v : g) v *= factor;
    set_grad(p, g);
    opt.step();
    factor *= growth;
  }
  return p.to_vector();
}

// A double-precision reference of torch's update rules, written from the formulas in
// torch.optim's documentation, for one scalar parameter under a constant gradient.
struct Reference {
  enum Kind { sgd, adam, adamw } kind;
  double lr, momentum = 0, dampening = 0, wd = 0, beta1 = 0.9, beta2 = 0.999, eps = 1e-8;
  bool nesterov = false;
  std::vector<double> run(double p, double g0, int steps) const {
    std::vector<double> out;
    double buf = 0, m = 0, v = 0;
    for (int t = 1; t <= steps; ++t) {
      double g = g0;
      if (kind == sgd) {
        if (wd != 0) g += wd * p;
        if (momentum != 0) {
          buf = t == 1 ? g : momentum * buf + (1 - dampening) * g;
          g = nesterov ? g + momentum * buf : buf;
        }
        p -= lr * g;
      } else {
        if (kind == adamw) p *= 1 - lr * wd;
        if (kind == adam) g += wd * p;
        m = beta1 * m + (1 - beta1) * g;
        v = beta2 * v + (1 - beta2) * g * g;
        const double m_hat = m / (1 - std::pow(beta1, t));
        const double v_hat = v / (1 - std::pow(beta2, t));
        p -= lr * m_hat / (std::sqrt(v_hat) + eps);
      }
      out.push_back(p);
    }
    return out;
  }
};

// Runs `make` over 5 steps and compares every step with the reference, element by element.
void check_against(const std::function<std::unique_ptr<Optimizer>(NamedTensors)>& make,
                   const Reference& ref) {
  Tensor p = make_param();
  auto opt = make({{"w", p}});
  const int steps = 5;
  std::vector<std::vector<double>> expected;
  for (std::size_t i = 0; i < kStart.size(); ++i) expected.push_back(ref.run(kStart[i], kGrad[i], steps));
  for (int s = 0; s < steps; ++s) {
    std::vector<float> got = run(*opt, p, 1);
    for (std::size_t i = 0; i < kStart.size(); ++i) {
      INFO("step " << s + 1 << " element " << i);
      // float32 arithmetic against double: a few ulps of the parameter.
      REQUIRE(got[i] == Approx(expected[i][static_cast<std::size_t>(s)]).epsilon(2e-6).margin(1e-7));
    }
  }
  REQUIRE(opt->steps() == steps);
}

}  // namespace

TEST_CASE("nn: plain SGD moves by -lr * grad per step", "[nn][optim]") {
  Tensor p = make_param();
  SGD opt({{"w", p}}, {.lr = 0.1});
  auto got = run(opt, p, 3);
  for (std::size_t i = 0; i < kStart.size(); ++i)
    REQUIRE(got[i] == Approx(kStart[i] - 3 * 0.1 * kGrad[i]).epsilon(1e-6));
  check_against([](NamedTensors ps) { return std::make_unique<SGD>(ps, SgdOptions{.lr = 0.1}); },
                {.kind = Reference::sgd, .lr = 0.1});
}

TEST_CASE("nn: SGD momentum follows the closed form of a geometric series", "[nn][optim]") {
  // Constant g: buf_1 = g, buf_t = mu buf + g, so p_t = p_0 - lr g sum_{k=1..t} (1 - mu^k)/(1 - mu).
  const double lr = 0.05, mu = 0.9;
  Tensor p = make_param();
  SGD opt({{"w", p}}, {.lr = lr, .momentum = mu});
  for (int t = 1; t <= 4; ++t) {
    auto got = run(opt, p, 1);
    double series = 0;
    for (int k = 1; k <= t; ++k) series += (1 - std::pow(mu, k)) / (1 - mu);
    for (std::size_t i = 0; i < kStart.size(); ++i)
      REQUIRE(got[i] == Approx(kStart[i] - lr * kGrad[i] * series).epsilon(2e-6));
  }
  check_against(
      [&](NamedTensors ps) { return std::make_unique<SGD>(ps, SgdOptions{.lr = lr, .momentum = mu}); },
      {.kind = Reference::sgd, .lr = lr, .momentum = mu});
  check_against(
      [&](NamedTensors ps) {
        return std::make_unique<SGD>(ps, SgdOptions{.lr = lr, .momentum = mu, .dampening = 0.3});
      },
      {.kind = Reference::sgd, .lr = lr, .momentum = mu, .dampening = 0.3});
}

TEST_CASE("nn: SGD nesterov and weight decay match torch's update", "[nn][optim]") {
  check_against(
      [](NamedTensors ps) {
        return std::make_unique<SGD>(ps, SgdOptions{.lr = 0.05, .momentum = 0.8, .nesterov = true});
      },
      {.kind = Reference::sgd, .lr = 0.05, .momentum = 0.8, .nesterov = true});
  check_against(
      [](NamedTensors ps) {
        return std::make_unique<SGD>(ps, SgdOptions{.lr = 0.05, .weight_decay = 0.1});
      },
      {.kind = Reference::sgd, .lr = 0.05, .wd = 0.1});
  check_against(
      [](NamedTensors ps) {
        return std::make_unique<SGD>(
            ps, SgdOptions{.lr = 0.05, .momentum = 0.9, .weight_decay = 0.01, .nesterov = true});
      },
      {.kind = Reference::sgd, .lr = 0.05, .momentum = 0.9, .wd = 0.01, .nesterov = true});
  // Nesterov needs momentum, as in torch.
  Tensor p = make_param();
  REQUIRE_THROWS_WITH(SGD({{"w", p}}, {.lr = 0.1, .nesterov = true}), Catch::Contains("nesterov"));
}

TEST_CASE("nn: Adam with a constant gradient moves by lr * g / (|g| + eps) per step",
          "[nn][optim]") {
  // With bias correction m_hat = g and v_hat = g^2 exactly, whatever the step.
  const double lr = 0.01;
  Tensor p = make_param();
  Adam opt({{"w", p}}, {.lr = lr});
  auto got = run(opt, p, 4);
  for (std::size_t i = 0; i < kStart.size(); ++i) {
    const double g = kGrad[i];
    REQUIRE(got[i] == Approx(kStart[i] - 4 * lr * g / (std::abs(g) + 1e-8)).epsilon(2e-6));
  }
  check_against([](NamedTensors ps) { return std::make_unique<Adam>(ps, AdamOptions{.lr = 0.01}); },
                {.kind = Reference::adam, .lr = 0.01});
  check_against(
      [](NamedTensors ps) {
        return std::make_unique<Adam>(ps, AdamOptions{.lr = 0.02, .beta1 = 0.5, .beta2 = 0.9, .eps = 0.1});
      },
      {.kind = Reference::adam, .lr = 0.02, .beta1 = 0.5, .beta2 = 0.9, .eps = 0.1});
}

TEST_CASE("nn: Adam weight decay is L2 on the gradient, AdamW's is decoupled", "[nn][optim]") {
  check_against(
      [](NamedTensors ps) {
        return std::make_unique<Adam>(ps, AdamOptions{.lr = 0.01, .eps = 1e-3, .weight_decay = 0.5});
      },
      {.kind = Reference::adam, .lr = 0.01, .wd = 0.5, .eps = 1e-3});
  check_against(
      [](NamedTensors ps) {
        return std::make_unique<AdamW>(ps, AdamOptions{.lr = 0.01, .eps = 1e-3, .weight_decay = 0.5});
      },
      {.kind = Reference::adamw, .lr = 0.01, .wd = 0.5, .eps = 1e-3});
  // The two really differ (so the checks above tell them apart).
  Tensor a = make_param(), b = make_param();
  Adam adam({{"w", a}}, {.lr = 0.01, .weight_decay = 0.5});
  AdamW adamw({{"w", b}}, {.lr = 0.01, .weight_decay = 0.5});
  REQUIRE(run(adam, a, 3) != run(adamw, b, 3));
  REQUIRE(adam.kind() == "adam");
  REQUIRE(adamw.kind() == "adamw");
}

TEST_CASE("nn: a parameter without a gradient is skipped, state and step included",
          "[nn][optim]") {
  Tensor used = make_param(), unused = make_param();
  Adam opt({{"used", used}, {"unused", unused}}, {.lr = 0.01});
  for (int s = 0; s < 3; ++s) {
    opt.zero_grad();
    set_grad(used, kGrad);
    opt.step();
  }
  REQUIRE(unused.to_vector() == kStart);
  for (auto& [name, t] : opt.state()) REQUIRE(name.rfind("used.", 0) == 0);
  // Its first update, when a gradient arrives, is a first step: -lr * sign(g).
  set_grad(unused, kGrad);
  opt.step();
  for (std::size_t i = 0; i < kStart.size(); ++i)
    REQUIRE(unused.to_vector()[i] == Approx(kStart[i] - 0.01 * (kGrad[i] > 0 ? 1 : -1)).epsilon(1e-6));
}

TEST_CASE("nn: optimizer state export and import resume bit-exactly", "[nn][optim]") {
  auto check = [](const std::function<std::unique_ptr<Optimizer>(NamedTensors)>& make) {
    Tensor a = make_param();
    auto original = make({{"enc.0.weight", a}});
    run(*original, a, 3, 1.5f);
    std::map<std::string, Tensor> saved;
    for (auto& [name, t] : original->state()) saved.emplace(name, t);
    REQUIRE_FALSE(saved.empty());

    Tensor b = a.clone().set_requires_grad(true);
    auto resumed = make({{"enc.0.weight", b}});
    resumed->load_state(saved);
    Tensor c = a.clone().set_requires_grad(true);
    auto fresh = make({{"enc.0.weight", c}});  // same values, no state: must differ

    // A changing gradient, so Adam's moments matter (under a constant one its steps do not).
    run(*original, a, 2, 0.5f);
    run(*resumed, b, 2, 0.5f);
    run(*fresh, c, 2, 0.5f);
    REQUIRE(std::memcmp(a.data(), b.data(), sizeof(float) * 6) == 0);
    REQUIRE(std::memcmp(a.data(), c.data(), sizeof(float) * 6) != 0);
  };
  check([](NamedTensors ps) { return std::make_unique<Adam>(ps, AdamOptions{.lr = 0.01}); });
  check([](NamedTensors ps) {
    return std::make_unique<AdamW>(ps, AdamOptions{.lr = 0.01, .weight_decay = 0.1});
  });
  check([](NamedTensors ps) {
    return std::make_unique<SGD>(ps, SgdOptions{.lr = 0.01, .momentum = 0.9, .nesterov = true});
  });

  Tensor p = make_param();
  Adam opt({{"w", p}}, {.lr = 0.01});
  run(opt, p, 2);
  std::map<std::string, Tensor> state;
  for (auto& [name, t] : opt.state()) state.emplace(name, t);
  REQUIRE(state.size() == 3);
  REQUIRE(state.at("w.step").item() == 2.0f);
  REQUIRE(state.at("w.exp_avg").shape() == Shape{2, 3});

  auto bad = state;
  bad["v.exp_avg"] = Tensor::zeros({2, 3});
  REQUIRE_THROWS_WITH(opt.load_state(bad), Catch::Contains("v.exp_avg") && Catch::Contains("no parameter"));
  bad = state;
  bad["w.momentum_buffer"] = Tensor::zeros({2, 3});
  REQUIRE_THROWS_WITH(opt.load_state(bad), Catch::Contains("unknown field 'momentum_buffer'"));
  bad = state;
  bad["w.exp_avg"] = Tensor::zeros({3, 2});
  REQUIRE_THROWS_WITH(opt.load_state(bad), Catch::Contains("w.exp_avg") && Catch::Contains("[3, 2]"));
  bad = state;
  bad.erase("w.exp_avg_sq");
  REQUIRE_THROWS_WITH(opt.load_state(bad), Catch::Contains("lacks field 'exp_avg_sq'"));
  bad = state;
  bad["w.step"] = Tensor::scalar(1.5f);
  REQUIRE_THROWS_WITH(opt.load_state(bad), Catch::Contains("w.step"));
  // A failed load changes nothing.
  auto after = opt.state();
  REQUIRE(after.size() == 3);
  for (auto& [name, t] : after) REQUIRE(t.to_vector() == state.at(name).to_vector());
}

TEST_CASE("nn: optimizers reject bad parameters and hyperparameters", "[nn][optim]") {
  Tensor p = make_param();
  REQUIRE_THROWS_WITH(SGD({{"w", p}, {"w", make_param()}}, {}), Catch::Contains("'w' appears twice"));
  REQUIRE_THROWS_WITH(SGD({{"w", p}, {"v", p}}, {}), Catch::Contains("same tensor"));
  REQUIRE_THROWS(SGD({{"w", p}}, {.lr = -1}));
  REQUIRE_THROWS(Adam({{"w", p}}, {.beta1 = 1.0}));
  REQUIRE_THROWS(Adam({{"w", p}}, {.eps = -1}));
  Adam opt({{"w", p}}, {});
  REQUIRE_THROWS(opt.set_lr(std::nan("")));
  opt.set_lr(0.5);
  REQUIRE(opt.lr() == 0.5);
  REQUIRE(opt.hyperparameters()["lr"] == 0.5);
}

TEST_CASE("nn: make_optimizer builds the optimizer its options name", "[nn][optim]") {
  OptimizerOptions train;
  train.kind = "adamw";
  train.lr = 1e-3;
  train.weight_decay = 0.01;
  train.beta1 = 0.8;
  train.beta2 = 0.99;
  train.eps = 1e-6;
  Tensor p = make_param();
  auto opt = make_optimizer(train, {{"w", p}});
  REQUIRE(opt->kind() == "adamw");
  REQUIRE(opt->lr() == 1e-3);
  auto* adam = dynamic_cast<Adam*>(opt.get());
  REQUIRE(adam);
  REQUIRE(adam->options().beta1 == 0.8);
  REQUIRE(adam->options().beta2 == 0.99);
  REQUIRE(adam->options().eps == 1e-6);
  REQUIRE(adam->options().weight_decay == 0.01);
  train.kind = "sgd";
  train.nesterov = true;
  auto sgd = make_optimizer(train, {{"w", p}});
  REQUIRE(dynamic_cast<SGD&>(*sgd).options().nesterov);
  REQUIRE(dynamic_cast<SGD&>(*sgd).options().momentum == 0.9);
  train.kind = "adagrad";
  REQUIRE_THROWS_WITH(make_optimizer(train, {{"w", p}}), Catch::Contains("adagrad"));
  // (Wrong types and missing keys of a config file are the config loader's: test_train_config.)
}

TEST_CASE("nn: LR schedules follow PyTorch's closed forms", "[nn][optim][schedule]") {
  auto constant = LrSchedule::constant(0.1);
  REQUIRE(constant.lr_at(0) == 0.1);
  REQUIRE(constant.lr_at(1000) == 0.1);

  // StepLR(step_size=3, gamma=0.5)
  auto step = LrSchedule::step(0.1, 3, 0.5);
  const double step_expected[] = {0.1, 0.1, 0.1, 0.05, 0.05, 0.05, 0.025};
  for (int e = 0; e < 7; ++e) REQUIRE(step.lr_at(e) == Approx(step_expected[e]).epsilon(1e-12));

  // CosineAnnealingLR(T_max=10, eta_min=0.001): ends of the half cosine and its midpoint.
  auto cosine = LrSchedule::cosine(0.1, 10, 0.001);
  REQUIRE(cosine.lr_at(0) == Approx(0.1).epsilon(1e-12));
  REQUIRE(cosine.lr_at(5) == Approx(0.0505).epsilon(1e-12));
  REQUIRE(cosine.lr_at(10) == Approx(0.001).epsilon(1e-12));
  // torch's recursive (chainable) form gives the same numbers.
  double recursive = 0.1;
  for (int e = 1; e <= 9; ++e) {
    recursive = (1 + std::cos(std::numbers::pi * e / 10)) / (1 + std::cos(std::numbers::pi * (e - 1) / 10)) *
                    (recursive - 0.001) + 0.001;
    REQUIRE(cosine.lr_at(e) == Approx(recursive).epsilon(1e-10));
  }

  // PolynomialLR(total_iters=10, power=0.9)
  auto poly = LrSchedule::poly(0.1, 10, 0.9);
  REQUIRE(poly.lr_at(0) == Approx(0.1).epsilon(1e-12));
  REQUIRE(poly.lr_at(5) == Approx(0.1 * std::pow(0.5, 0.9)).epsilon(1e-12));
  REQUIRE(poly.lr_at(10) == 0.0);
  REQUIRE(poly.lr_at(12) == 0.0);
  recursive = 0.1;
  for (int e = 1; e <= 9; ++e) {
    recursive *= std::pow((1.0 - e / 10.0) / (1.0 - (e - 1) / 10.0), 0.9);
    REQUIRE(poly.lr_at(e) == Approx(recursive).epsilon(1e-10));
  }
  // PolynomialLR's default power 1 is linear.
  REQUIRE(LrSchedule::poly(1.0, 4, 1.0).lr_at(1) == Approx(0.75).epsilon(1e-12));

  REQUIRE_THROWS(step.lr_at(-1));
  REQUIRE_THROWS(LrSchedule::step(0.1, 0, 0.5));
  REQUIRE_THROWS(LrSchedule::cosine(0.1, 0));
}

TEST_CASE("nn: LR schedules are built from their options", "[nn][optim][schedule]") {
  ScheduleOptions train;
  train.kind = "cosine";
  train.step_size = 5;
  auto cosine = LrSchedule::from_options(train, 0.01, 20);
  REQUIRE(cosine.name() == "cosine");
  REQUIRE(cosine.lr_at(10) == Approx(0.005).epsilon(1e-12));
  train.kind = "step";
  REQUIRE(LrSchedule::from_options(train, 0.01, 20).lr_at(5) == Approx(0.001).epsilon(1e-12));
  train.kind = "poly";
  REQUIRE(LrSchedule::from_options(train, 0.01, 20).lr_at(20) == 0.0);
  train.kind = "constant";
  REQUIRE(LrSchedule::from_options(train, 0.01, 20).lr_at(7) == 0.01);
  train.kind = "exponential";
  REQUIRE_THROWS_WITH(LrSchedule::from_options(train, 0.01, 20), Catch::Contains("exponential"));
  train.kind = "step";
  train.step_size = 0;
  REQUIRE_THROWS(LrSchedule::from_options(train, 0.01, 20));
}
