// The trainer on small in-memory samples: it learns, checkpoints, resumes bit-exactly after an
// interrupt, and stops with a clear message on a NaN loss, gradient, weight or BN statistic.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <functional>
#include <numeric>

#include "train/core/config.h"
#include "train/core/conv_algorithms.h"
#include "nn/conv_algorithm.h"
#include "nn/atomic_file.h"
#include "nn/checkpoint.h"
#include "nn/safetensors.h"
#include "nn/precision.h"
#include "nn/rng.h"
#include "nn/threads.h"
#include "train/core/interrupt.h"
#include "train/core/metrics_log.h"
#include "train/core/trainer.h"
#include "tests/toy_samples.h"
#include "tests/test_helpers.h"

using namespace roadfuse;
namespace fs = std::filesystem;

namespace {

nlohmann::json toy_json(int epochs) { return test::toy_config_json(epochs, 3e-3); }

train::RunConfig toy_config(const nlohmann::json& c) { return train::run_config(c, "toy config"); }
train::RunConfig toy_config(int epochs) { return toy_config(toy_json(epochs)); }

train::Subset all_of(const train::SampleSet& set, int64_t begin, int64_t end) {
  return test::samples_between(set, begin, end);
}

std::vector<double> step_losses(const std::string& dir) {
  std::vector<double> out;
  const train::MetricsLog log(dir);
  for (const auto& r : log.records())
    if (r.at("kind") == "step") out.push_back(r.at("loss").get<double>());
  return out;
}

// A 6-epoch toy training (samples 0-15 train, 16-23 validate) with train.<key> = value: its step
// losses and best validation MaxF. `check` sees the run folder before it is removed.
struct ToyRun {
  std::vector<double> losses;
  double best_val_maxf = 0;
};
ToyRun train_toy_with(const train::SampleSet& samples, const std::string& key, const std::string& value,
                      const std::function<void(const std::string&)>& check) {
  nlohmann::json c = toy_json(6);
  c["train"][key] = value;
  train::TrainOptions o;
  o.config = toy_config(c);
  o.out_dir = roadfuse::test::fresh_path(key + "_" + value);
  const train::TrainResult r = train_model(o, all_of(samples, 0, 16), all_of(samples, 16, 24));
  REQUIRE(r.finished);
  ToyRun run{step_losses(o.out_dir), r.best_val_maxf};
  check(o.out_dir);
  fs::remove_all(o.out_dir);
  return run;
}

}  // namespace

TEST_CASE("train: a small U-Net learns the toy road and keeps best and last checkpoints",
          "[train][trainer]") {
  nn::set_num_threads(2);
  test::ToySamples samples(24, 24, 20, 1);
  train::TrainOptions o;
  o.config = toy_config(6);
  o.out_dir = roadfuse::test::fresh_path("learn");
  const train::TrainResult r = train_model(o, all_of(samples, 0, 16), all_of(samples, 16, 24));
  REQUIRE(r.finished);
  REQUIRE(r.epochs_done == 6);
  REQUIRE(r.steps == 6 * 4);
  CHECK(r.best_val_maxf > 0.9);
  CHECK(fs::exists(o.out_dir + "/best.safetensors"));
  CHECK(fs::exists(o.out_dir + "/last.safetensors"));
  // The model file names its optimizer file, tagged with the step; no other one is left.
  const nn::CheckpointPaths pair = nn::committed_checkpoint_paths(o.out_dir + "/last.safetensors");
  CHECK(pair.optimizer == o.out_dir + "/last.optim.step24.safetensors");
  CHECK(fs::exists(pair.optimizer));
  int optimizer_files = 0;
  for (const auto& e : fs::directory_iterator(o.out_dir))
    optimizer_files += e.path().filename().string().rfind("last.optim", 0) == 0;
  CHECK(optimizer_files == 1);
  CHECK(fs::exists(o.out_dir + "/config.resolved.json"));
  CHECK(fs::exists(o.out_dir + "/metrics.csv"));
  const std::vector<double> losses = step_losses(o.out_dir);
  REQUIRE(losses.size() == 24);
  const double first_epoch = std::accumulate(losses.begin(), losses.begin() + 4, 0.0) / 4;
  const double last_epoch = std::accumulate(losses.end() - 4, losses.end(), 0.0) / 4;
  // The first epoch starts at the prior's loss (train.head_bias: the entropy of the road share,
  // ~0.69 here), the best any constant can do; the net must learn below it.
  CHECK(last_epoch < 0.95 * first_epoch);
  fs::remove_all(o.out_dir);
}

TEST_CASE("train: an interrupted run resumes to the same numbers as an uninterrupted one",
          "[train][trainer][resume]") {
  nn::set_num_threads(2);
  test::ToySamples samples(20, 24, 20, 2);
  const train::Subset train = all_of(samples, 0, 14), val = all_of(samples, 14, 20);
  // With dropout the masks must continue the same stream too (the checkpoint carries it).
  const double dropout = GENERATE(0.0, 0.3);
  INFO("dropout " << dropout);

  train::TrainOptions straight;
  nlohmann::json with_dropout = toy_json(3);
  with_dropout["model"]["dropout"] = dropout;
  straight.config = toy_config(with_dropout);
  straight.out_dir = roadfuse::test::fresh_path("straight");
  const train::TrainResult a = train_model(straight, train, val);
  REQUIRE(a.finished);

  train::TrainOptions broken = straight;
  broken.out_dir = roadfuse::test::fresh_path("broken");
  // A real SIGINT in the middle of epoch 2 (14 samples = 4 steps per epoch; step 6 is mid-epoch).
  broken.after_step = [](int64_t step, fusion::FusionModel&) {
    if (step == 6) std::raise(SIGINT);
  };
  const train::TrainResult b = train_model(broken, train, val);
  REQUIRE(b.interrupted);
  REQUIRE_FALSE(b.finished);
  train::clear_interrupt();

  train::TrainOptions resumed = broken;
  resumed.after_step = nullptr;
  resumed.resume = true;
  const train::TrainResult c = train_model(resumed, train, val);
  REQUIRE(c.finished);
  CHECK(c.steps == a.steps);
  CHECK(c.best_val_maxf == a.best_val_maxf);
  CHECK(step_losses(resumed.out_dir) == step_losses(straight.out_dir));
  // The final weights are bit-identical: compare the tensor bytes (metadata holds no paths).
  CHECK(nn::read_file(straight.out_dir + "/last.safetensors") ==
        nn::read_file(resumed.out_dir + "/last.safetensors"));
  fs::remove_all(straight.out_dir);
  fs::remove_all(broken.out_dir);
}

TEST_CASE("train: resume without a checkpoint and a NaN loss are clear errors", "[train][trainer]") {
  nn::set_num_threads(2);
  test::ToySamples samples(8, 24, 20, 3);
  train::TrainOptions o;
  o.config = toy_config(1);
  o.out_dir = roadfuse::test::fresh_path("errors");
  o.resume = true;
  REQUIRE_THROWS_WITH(train_model(o, all_of(samples, 0, 8), all_of(samples, 0, 0)),
                      Catch::Contains("no checkpoint to resume from"));
  o.resume = false;
  nlohmann::json diverging = toy_json(3);
  diverging["train"]["lr"] = 1e30;  // diverges at once
  o.config = toy_config(diverging);
  REQUIRE_THROWS_WITH(train_model(o, all_of(samples, 0, 8), all_of(samples, 0, 0)),
                      Catch::Contains("loss became") && Catch::Contains("train.lr"));
  fs::remove_all(o.out_dir);
}

namespace {

// The first state_dict entry whose name contains `part`, e.g. a BatchNorm running_var.
nn::Tensor tensor_named(const fusion::FusionModel& model, const std::string& part, std::string& name) {
  for (const auto& [n, t] : model.state_dict())
    if (n.find(part) != std::string::npos) {
      name = n;
      return t;
    }
  FAIL("no tensor named *" << part << "*");
  return {};
}

}  // namespace

TEST_CASE("train: a non-finite weight or BatchNorm statistic stops the run, naming it, and no "
          "checkpoint holds it", "[train][trainer]") {
  nn::set_num_threads(2);
  test::ToySamples samples(14, 24, 20, 4);  // 14 samples, batch 4: 4 steps per epoch
  const train::Subset train = all_of(samples, 0, 14), val = all_of(samples, 0, 4);
  train::TrainOptions o;
  nlohmann::json with_bn = toy_json(3);
  with_bn["model"]["batch_norm"] = true;
  o.config = toy_config(with_bn);
  o.out_dir = roadfuse::test::fresh_path("nonfinite");

  // A NaN in a running variance in the middle of epoch 2 (the loss stays finite in train mode).
  std::string poked;
  o.after_step = [&poked](int64_t step, fusion::FusionModel& model) {
    if (step == 6) tensor_named(model, "running_var", poked).data()[1] = std::nanf("");
  };
  REQUIRE_THROWS_WITH(train_model(o, train, val),
                      Catch::Contains("BatchNorm statistic became non-finite") &&
                          Catch::Contains("epoch 2, step 2 (global step 6)") &&
                          Catch::Contains("holds NaN at index 1") && Catch::Contains("train.lr") &&
                          Catch::Contains(o.out_dir + "/last.safetensors"));
  REQUIRE(poked.find("running_var") != std::string::npos);
  INFO(poked);
  // The checkpoints are those of epoch 1, finite and loadable.
  for (const char* file : {"/last.safetensors", "/best.safetensors"}) {
    const nn::SafetensorsFile f = nn::load_safetensors(o.out_dir + file);
    CHECK(f.metadata.at("step") == "4");
    CHECK(std::isfinite(f.tensors.at(poked).data()[1]));
  }

  // +inf in a weight at the last step of epoch 1: stopped before the epoch's checkpoints.
  fs::remove_all(o.out_dir);
  o.after_step = [&poked](int64_t step, fusion::FusionModel& model) {
    if (step == 4) tensor_named(model, "conv1.weight", poked).data()[0] = INFINITY;
  };
  try {
    train_model(o, train, val);
    FAIL("a non-finite weight did not stop training");
  } catch (const std::runtime_error& e) {
    const std::string message = e.what();
    CHECK_THAT(message, Catch::Contains("a weight became non-finite at epoch 1, step 4 (global step 4)") &&
                            Catch::Contains("'" + poked + "' holds +inf at index 0") &&
                            Catch::Contains("(none yet)"));
  }
  CHECK_FALSE(fs::exists(o.out_dir + "/last.safetensors"));
  CHECK_FALSE(fs::exists(o.out_dir + "/best.safetensors"));
  fs::remove_all(o.out_dir);
}

TEST_CASE("train: head_bias prior starts the head at the logit of the road share", "[train][trainer]") {
  const test::ToySamples set(6, 24, 20, 5);
  const train::Subset subset = all_of(set, 0, 6);
  // The share, counted here from the samples' masks (valid pixels only).
  std::vector<float> input(24 * 20), road(24 * 20), valid(24 * 20);
  double on = 0, all = 0;
  for (int64_t i = 0; i < 6; ++i) {
    set.copy(i, -1, input.data(), road.data(), valid.data());
    for (std::size_t p = 0; p < road.size(); ++p) on += road[p] * valid[p], all += valid[p];
  }
  const double share = on / all;
  REQUIRE(share > 0.3);
  REQUIRE(share < 0.8);
  CHECK(train::road_share(subset) == Approx(share).epsilon(1e-12));

  train::RunConfig config = toy_config(1);
  fusion::FusionModel model(config.model);
  const float before = model.head().bias.data()[0];
  const float bias = train::set_head_bias_prior(model, subset, 1.0);
  CHECK(bias == Approx(std::log(share / (1 - share))).epsilon(1e-6));
  CHECK(model.head().bias.data()[0] == bias);
  CHECK(bias != before);
  // pos_weight w: the BCE-optimal constant logit is log(w s / (1 - s)).
  CHECK(train::set_head_bias_prior(model, subset, 3.0) == Approx(std::log(3 * share / (1 - share))).epsilon(1e-6));

  // In a run: "prior" (the default) starts there, "init" keeps the initialisation; a run's first
  // logged loss (before the first update) is then about the entropy of the share.
  auto first_loss = [&](const std::string& head_bias) {
    nlohmann::json j = toy_json(1);
    j["train"]["head_bias"] = head_bias;
    const std::string dir = roadfuse::test::fresh_path("head_bias_" + head_bias);
    train::TrainOptions options;
    options.config = toy_config(j);
    options.out_dir = dir;
    options.label = "head_bias";
    train::train_model(options, subset, all_of(set, 0, 2));
    const std::vector<double> losses = step_losses(dir);
    fs::remove_all(dir);
    REQUIRE(!losses.empty());
    return losses.front();
  };
  CHECK(toy_config(toy_json(1)).train.head_bias == "prior");
  const double entropy = -(share * std::log(share) + (1 - share) * std::log(1 - share));
  const double prior_loss = first_loss("prior");
  CHECK(std::abs(prior_loss - entropy) < 0.05);
  CHECK(first_loss("init") != prior_loss);

  nlohmann::json bad = toy_json(1);
  bad["train"]["head_bias"] = "zero";
  CHECK_THROWS_WITH(toy_config(bad), Catch::Contains("train.head_bias"));
}

TEST_CASE("train: train.precision bf16 learns the toy road as fp32 does", "[train][trainer][bf16]") {
  if (!nn::bf16_supported()) {
    WARN("skipped: " << nn::bf16_unsupported_reason());
    return;
  }
  nn::set_num_threads(2);
  test::ToySamples samples(24, 24, 20, 1);
  auto run = [&](const std::string& precision, std::vector<double>& losses) {
    const ToyRun r = train_toy_with(samples, "precision", precision, [&](const std::string& dir) {
      const nlohmann::json resolved = nlohmann::json::parse(nn::read_file(dir + "/config.resolved.json"));
      CHECK(resolved["train"]["precision"] == precision);
    });
    losses = r.losses;
    return r.best_val_maxf;
  };
  std::vector<double> fp32, bf16;
  const double maxf32 = run("fp32", fp32);
  const double maxf16 = run("bf16", bf16);
  REQUIRE(fp32.size() == 24);
  REQUIRE(bf16.size() == 24);
  CHECK(fp32 != bf16);  // the bf16 run did round
  CHECK(fp32.front() == Approx(bf16.front()).epsilon(0.01));  // same weights, same batch
  // The tolerance: the mean loss of the last epoch within 10 % of fp32's (bf16 rounds each conv
  // operand by up to 2^-8; over 24 Adam steps the runs drift apart, but must learn alike), and
  // the best validation MaxF within 0.02.
  const double last32 = std::accumulate(fp32.end() - 4, fp32.end(), 0.0) / 4;
  const double last16 = std::accumulate(bf16.end() - 4, bf16.end(), 0.0) / 4;
  CHECK(std::fabs(last16 - last32) <= 0.10 * last32);
  CHECK(last16 < 0.95 * std::accumulate(bf16.begin(), bf16.begin() + 4, 0.0) / 4);
  CHECK(std::fabs(maxf16 - maxf32) <= 0.02);
}

TEST_CASE("train: train.precision bf16 is refused where bf16 is not supported",
          "[train][trainer][bf16]") {
  setenv("ROADFUSE_DISABLE_BF16", "1", 1);
  test::ToySamples samples(8, 24, 20, 1);
  nlohmann::json c = toy_json(1);
  c["train"]["precision"] = "bf16";
  train::TrainOptions o;
  o.config = toy_config(c);  // the config itself is valid anywhere (a checkpoint may hold it)
  o.out_dir = roadfuse::test::fresh_path("precision_refused");
  CHECK_THROWS_WITH(train_model(o, all_of(samples, 0, 4), all_of(samples, 4, 8)),
                    Catch::StartsWith("train.precision: \"bf16\": ") &&
                        Catch::Contains("ROADFUSE_DISABLE_BF16"));
  unsetenv("ROADFUSE_DISABLE_BF16");
  CHECK_FALSE(fs::exists(o.out_dir + "/last.safetensors"));
  fs::remove_all(o.out_dir);
}

TEST_CASE("train: train.conv_algorithm winograd learns the toy road as direct does",
          "[train][trainer][winograd]") {
  nn::set_num_threads(2);
  test::ToySamples samples(24, 24, 20, 1);
  auto run = [&](const std::string& algorithm, std::vector<double>& losses) {
    const ToyRun r = train_toy_with(samples, "conv_algorithm", algorithm, [](const std::string& dir) {
      CHECK_FALSE(fs::exists(dir + "/conv_algorithms.json"));  // only auto records one
    });
    losses = r.losses;
    return r.best_val_maxf;
  };
  std::vector<double> direct, winograd;
  const double maxf_direct = run("direct", direct);
  const double maxf_winograd = run("winograd", winograd);
  REQUIRE(direct.size() == 24);
  REQUIRE(winograd.size() == 24);
  CHECK(direct != winograd);  // the Winograd kernels ran
  // Same weights and batch: the first loss agrees to the kernels' error (about 1e-6 relative,
  // nn/conv_winograd.h); the runs then drift apart by rounding only, so they learn alike.
  CHECK(direct.front() == Approx(winograd.front()).epsilon(1e-4));
  const double last_direct = std::accumulate(direct.end() - 4, direct.end(), 0.0) / 4;
  const double last_winograd = std::accumulate(winograd.end() - 4, winograd.end(), 0.0) / 4;
  CHECK(std::fabs(last_winograd - last_direct) <= 0.05 * last_direct);
  CHECK(std::fabs(maxf_winograd - maxf_direct) <= 0.02);
}

TEST_CASE("train: train.conv_algorithm auto records its choices, and a rerun and a resume use "
          "the recorded ones without measuring", "[train][trainer][winograd]") {
  nn::set_num_threads(2);
  test::ToySamples samples(12, 24, 20, 3);
  const train::Subset train = all_of(samples, 0, 8), val = all_of(samples, 8, 12);
  auto options = [&](const std::string& algorithm, const std::string& dir) {
    nlohmann::json c = toy_json(2);
    c["train"]["conv_algorithm"] = algorithm;
    train::TrainOptions o;
    o.config = toy_config(c);
    o.out_dir = roadfuse::test::fresh_path(dir);
    return o;
  };
  // A fresh auto run measures every 3x3 layer shape once and records the choices.
  nn::set_conv_algorithm_choices({});
  const train::TrainOptions fresh = options("auto", "auto_fresh");
  const int before = nn::conv_algorithm_measurements();
  REQUIRE(train_model(fresh, train, val).finished);
  const std::string file = fresh.out_dir + "/conv_algorithms.json";
  REQUIRE(fs::exists(file));
  const nn::ConvAlgorithmChoices recorded = train::read_conv_algorithms(file);
  // base 4, depth 2 on 1 channel: C1 O4, C4 O4, C4 O8, C8 O8, C8 O16, C16 O16, C16 O8, C8 O4.
  CHECK(recorded.size() == 8);
  CHECK(recorded.count("C1 O4 K3 p1") == 1);
  CHECK(nn::conv_algorithm_measurements() == before);  // measured by the trainer, not lazily
  CHECK(nn::conv_algorithm_choices() == recorded);

  // A resume reads the file: nothing is measured again.
  nn::set_conv_algorithm_choices({});
  train::TrainOptions resumed = fresh;
  resumed.resume = true;
  REQUIRE(train_model(resumed, train, val).finished);
  CHECK(nn::conv_algorithm_choices() == recorded);
  CHECK(train::read_conv_algorithms(file) == recorded);

  // The file decides: a run folder whose file says "winograd" for every layer trains exactly as
  // train.conv_algorithm winograd does, and one that says "direct" as direct does.
  for (const nn::ConvAlgorithm forced : {nn::ConvAlgorithm::winograd, nn::ConvAlgorithm::direct}) {
    const std::string name = nn::conv_algorithm_name(forced);
    INFO("every layer " << name);
    nn::ConvAlgorithmChoices all = recorded;
    for (auto& [key, algorithm] : all) algorithm = forced;
    const train::TrainOptions rerun = options("auto", "auto_" + name);
    fs::create_directories(rerun.out_dir);
    train::write_conv_algorithms(rerun.out_dir + "/conv_algorithms.json", all);
    const std::string before_text = nn::read_file(rerun.out_dir + "/conv_algorithms.json");
    REQUIRE(train_model(rerun, train, val).finished);
    const train::TrainOptions plain = options(name, "plain_" + name);
    REQUIRE(train_model(plain, train, val).finished);
    CHECK(step_losses(rerun.out_dir) == step_losses(plain.out_dir));
    // The same weights bit for bit (the files' metadata differ: it holds the config).
    const auto a = nn::load_safetensors(rerun.out_dir + "/last.safetensors").tensors;
    const auto b = nn::load_safetensors(plain.out_dir + "/last.safetensors").tensors;
    REQUIRE(a.size() == b.size());
    for (const auto& [tensor_name, t] : a) {
      INFO(tensor_name);
      const nn::Tensor& u = b.at(tensor_name);
      REQUIRE(t.numel() == u.numel());
      CHECK(std::equal(t.data(), t.data() + t.numel(), u.data()));
    }
    // Complete, so not rewritten.
    CHECK(nn::read_file(rerun.out_dir + "/conv_algorithms.json") == before_text);
    fs::remove_all(rerun.out_dir);
    fs::remove_all(plain.out_dir);
  }

  // A damaged file is a clear error naming it and the field.
  nn::write_file_atomic(file, R"({"layers": {"C1 O4 K3 p1": "fft"}})");
  CHECK_THROWS_WITH(train_model(resumed, train, val),
                    Catch::StartsWith(file + ": layers.\"C1 O4 K3 p1\": expected \"direct\" or "
                                             "\"winograd\", got \"fft\""));
  nn::write_file_atomic(file, "{");
  CHECK_THROWS_WITH(train_model(resumed, train, val), Catch::StartsWith(file + ": not valid JSON"));
  nn::set_conv_algorithm_choices({});
  fs::remove_all(fresh.out_dir);
}
