// The communicator and the data-parallel pieces, under `mpirun -np 2` (CMakeLists.txt registers
// this binary only when built with MPI). Every rank runs every case; a failing check on one rank
// fails the job.
#define CATCH_CONFIG_RUNNER
#include <catch2/catch.hpp>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

#include "fusion/model.h"
#include "nn/rng.h"
#include "nn/tensor.h"
#include "nn/threads.h"
#include "train/runs/cells.h"
#include "train/core/checkpoint_io.h"
#include "train/core/config.h"
#include "train/runs/data_parallel.h"
#include "train/runs/distributed.h"
#include "train/core/interrupt.h"
#include "train/core/metrics_log.h"
#include "train/core/trainer.h"
#include "tests/toy_samples.h"

using namespace roadfuse;
using train::world;

TEST_CASE("mpi: two ranks, launched by mpirun", "[mpi]") {
  REQUIRE(train::launched_by_mpi());
  REQUIRE(world().size() == 2);
  CHECK(train::ranks_on_this_host() == 2);
  CHECK(train::self().size() == 1);
  CHECK(train::self().rank() == 0);
}

TEST_CASE("mpi: collectives sum, gather and broadcast in rank order", "[mpi]") {
  const int r = world().rank();
  std::vector<float> f = {1.0f + r, 10.0f * r, -0.5f};
  world().allreduce_sum(f.data(), 3);
  CHECK(f == std::vector<float>{3.0f, 10.0f, -1.0f});
  std::vector<double> d = {0.25 * (r + 1)};
  world().allreduce_sum(d.data(), 1);
  CHECK(d[0] == 0.75);
  CHECK(world().allreduce_max(r == 1 ? 7 : 3) == 7);
  CHECK(world().allgather(100 + r) == std::vector<uint64_t>{100, 101});
  nlohmann::json j = r == 0 ? nlohmann::json{{"from", "root"}, {"n", 3}} : nlohmann::json();
  world().broadcast(j);
  CHECK(j == nlohmann::json{{"from", "root"}, {"n", 3}});
  std::string big = r == 0 ? std::string(1 << 20, 'x') : std::string("short");
  world().broadcast(big);
  CHECK(big.size() == (1u << 20));
  world().barrier();
}

TEST_CASE("mpi: json messages between ranks", "[mpi]") {
  if (world().rank() == 1) world().send_json(0, 5, {{"hello", 1}});
  if (world().rank() == 0) {
    CHECK(world().recv_json(1, 5) == nlohmann::json{{"hello", 1}});
    CHECK_FALSE(world().poll_json(5).has_value());
  }
  world().barrier();
}

TEST_CASE("mpi: batch shards split the global batch in rank order", "[mpi]") {
  CHECK(train::batch_shard(8, 12, 0, 2) == std::pair<int64_t, int64_t>{8, 10});
  CHECK(train::batch_shard(8, 12, 1, 2) == std::pair<int64_t, int64_t>{10, 12});
  CHECK(train::batch_shard(0, 1, 0, 2) == std::pair<int64_t, int64_t>{0, 0});
  CHECK(train::batch_shard(0, 1, 1, 2) == std::pair<int64_t, int64_t>{0, 1});
  CHECK(train::batch_shard(0, 5, 2, 3) == std::pair<int64_t, int64_t>{3, 5});
}

TEST_CASE("mpi: gradients are summed over ranks, and a gradient no rank has stays absent", "[mpi]") {
  const int r = world().rank();
  nn::Tensor a = nn::Tensor::zeros({3}, true), b = nn::Tensor::zeros({2}, true), c = nn::Tensor::zeros({1}, true);
  for (int i = 0; i < 3; ++i) a.grad()[i] = static_cast<float>(i + 10 * r);
  if (r == 1) b.grad()[1] = 4.0f;  // rank 0 has no gradient for b
  const nn::NamedTensors params = {{"a", a}, {"b", b}, {"c", c}};
  train::sum_gradients(world(), params);
  CHECK(std::vector<float>(a.grad(), a.grad() + 3) == std::vector<float>{10, 12, 14});
  REQUIRE(b.has_grad());
  CHECK(std::vector<float>(b.grad(), b.grad() + 2) == std::vector<float>{0, 4});
  CHECK_FALSE(c.has_grad());
}

TEST_CASE("mpi: the weight check fails on every rank when one rank's weights differ", "[mpi]") {
  fusion::ModelOptions options;
  options.base = 2;
  options.depth = 1;
  fusion::FusionModel model(options);
  const nn::NamedTensors params = model.named_parameters();
  CHECK_NOTHROW(train::check_ranks_agree(world(), params, "after step 1"));
  // One float of rank 1 moves by one ulp: caught, with both checksums in the message.
  if (world().rank() == 1) {
    nn::Tensor first = params.front().second;
    float* w = first.data();
    w[0] = std::nextafter(w[0], 1e9f);
  }
  try {
    train::check_ranks_agree(world(), params, "after step 2");
    FAIL("the disagreement was not detected");
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    CHECK(what.find("weights disagree after step 2") != std::string::npos);
    CHECK(what.find("rank 0 ") != std::string::npos);
    CHECK(what.find("rank 1 ") != std::string::npos);
  }
}

TEST_CASE("mpi: cells go out most expensive first, every cell once; a failed run's rest is skipped", "[mpi]") {
  // Run 0: 3 cheap folds; run 1: 2 expensive folds whose first fails.
  const std::vector<train::Cell> cells = {{0, 0, 1}, {0, 1, 1}, {0, 2, 1}, {1, 0, 5}, {1, 1, 5}};
  CHECK(train::cell_order(cells) == std::vector<std::size_t>{3, 4, 0, 1, 2});
  const auto outcomes = train::run_cells(world(), cells, [&](const train::Cell& c) {
    train::CellOutcome o;
    if (c.run == 1 && c.fold == 0) throw std::runtime_error("bad data in run 1");
    o.status = train::CellOutcome::Status::Done;
    o.test = {{"run", c.run}, {"fold", c.fold}, {"rank", world().rank()}};
    return o;
  });
  if (world().rank() != 0) {
    CHECK(outcomes.empty());
    return;
  }
  REQUIRE(outcomes.size() == 5);
  for (std::size_t i = 0; i < 3; ++i) {
    CHECK(outcomes[i].status == train::CellOutcome::Status::Done);
    CHECK(outcomes[i].test.at("fold") == cells[i].fold);
  }
  CHECK(outcomes[3].status == train::CellOutcome::Status::Failed);
  CHECK(outcomes[3].error == "bad data in run 1");
  // Cell 4 (the failed run's other fold) went out either before cell 3 failed (Done) or after
  // (Skipped, as one process would not start it); it never fails itself.
  CHECK(outcomes[4].status != train::CellOutcome::Status::Failed);
}

// --- data-parallel training, in process: the same train_model on world() and on self() ---

namespace {

namespace fs = std::filesystem;

train::RunConfig toy_config(bool batch_norm, bool sync_bn, int epochs = 3) {
  nlohmann::json c = test::toy_config_json(epochs, 1e-2);
  c["model"]["batch_norm"] = batch_norm;
  c["model"]["sync_bn"] = sync_bn;
  // The layer's own head bias: the road prior (the default) zeroes the head bias's first
  // gradient up to rounding, which Adam's g / sqrt(v) turns into a step of +-lr whose sign the
  // summation order decides, so 2 ranks and 1 process would part by more than rounding.
  c["train"]["head_bias"] = "init";
  return train::run_config(c, "toy config");
}

train::Subset all_of(const train::SampleSet& set, int64_t n) { return test::samples_between(set, 0, n); }

// A folder every rank names alike (rank 0's temp path), empty.
std::string shared_dir(const std::string& name) {
  nlohmann::json path = (fs::temp_directory_path() / ("roadfuse_mpi_" + name + "_" + std::to_string(::getpid()))).string();
  world().broadcast(path);
  if (world().is_root()) fs::remove_all(path.get<std::string>());
  world().barrier();
  return path.get<std::string>();
}

struct Trained {
  std::vector<std::vector<float>> weights;  // every parameter after the last step
  std::vector<std::vector<float>> first;    // ... after the first step of this call
  std::vector<double> losses;               // the logged step losses (rank 0)
  train::TrainResult result;
};

Trained train_on(const train::Communicator& group, const train::RunConfig& config,
                 const std::string& dir, int64_t samples, bool resume = false,
                 int64_t interrupt_at = -1) {
  test::ToySamples set({static_cast<int>(samples), 24, 20, 7, test::ToyScenes::Invalid::top_rows, false});
  train::TrainOptions o;
  o.config = config;
  o.out_dir = dir;
  o.group = &group;
  o.resume = resume;
  Trained t;
  o.after_step = [&](int64_t step, fusion::FusionModel& model) {
    t.weights.clear();
    for (const auto& [name, p] : model.named_parameters()) t.weights.emplace_back(p.data(), p.data() + p.numel());
    if (t.first.empty()) t.first = t.weights;
    if (step == interrupt_at && group.is_root()) train::note_interrupt(SIGINT);
  };
  t.result = train::train_model(o, all_of(set, samples), train::Subset{&set, {}});
  train::clear_interrupt();
  if (group.is_root()) {
    const train::MetricsLog log(dir);
    for (const auto& r : log.records())
      if (r.at("kind") == "step") t.losses.push_back(r.at("loss").get<double>());
  }
  return t;
}

// The largest |a - b| / max(|b|, 1e-3) over all weights.
double max_relative_difference(const std::vector<std::vector<float>>& a,
                               const std::vector<std::vector<float>>& b) {
  double worst = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i)
    for (std::size_t k = 0; k < a[i].size(); ++k) {
      const double x = a[i][k], y = b[i][k];
      worst = std::max(worst, std::abs(x - y) / std::max(std::abs(y), 1e-3));
    }
  return worst;
}

// 2 ranks x 2 samples per batch against 1 process x 4, 3 epochs of 3 steps (10 samples: the
// last batch of an epoch is 1 + 1). Rank 0 runs the single-process reference.
void check_equivalent(bool batch_norm, bool sync_bn, const char* what) {
  const train::RunConfig config = toy_config(batch_norm, sync_bn);
  const Trained dp = train_on(world(), config, shared_dir(std::string(what) + "_dp"), 10);
  REQUIRE(dp.result.finished);
  REQUIRE(dp.result.steps == 9);
  const std::string reference_dir = shared_dir(std::string(what) + "_one");
  if (world().is_root()) {
    const Trained one = train_on(train::self(), config, reference_dir, 10);
    REQUIRE(one.losses.size() == dp.losses.size());
    double worst_loss = 0.0;
    for (std::size_t i = 0; i < one.losses.size(); ++i)
      worst_loss = std::max(worst_loss, std::abs(one.losses[i] - dp.losses[i]) / one.losses[i]);
    const double worst_weight = max_relative_difference(dp.weights, one.weights);
    std::printf("%s: 2 ranks x 2 vs 1 x 4 after 9 Adam steps: loss rel. diff <= %.2g, weight rel. diff <= %.2g\n",
                what, worst_loss, worst_weight);
    // The same arithmetic summed in another order (per-rank partial sums of the gradients and
    // the loss): float rounding only, ~1e-7 relative per step, which Adam's g / sqrt(v) can
    // amplify for near-zero gradients; 1e-3 relative is far below what a wrong weighting of
    // the ranks' shares (tens of percent) or a missing gradient gives.
    CHECK(worst_loss < 1e-5);
    CHECK(worst_weight < 1e-3);
    // And training moved the weights far more than that since the first step: the comparison
    // is not of two models that hardly changed.
    CHECK(max_relative_difference(one.weights, one.first) > 30 * worst_weight);
  }
  world().barrier();
}

}  // namespace

TEST_CASE("mpi: data-parallel training without batch norm equals one process on the whole batch", "[mpi][train]") {
  check_equivalent(false, false, "no batch norm");
}

TEST_CASE("mpi: with sync_bn, batch norm over 2 ranks equals one process on the whole batch", "[mpi][train]") {
  check_equivalent(true, true, "sync_bn");
}

TEST_CASE("mpi: per-rank batch norm is not the whole batch's (what sync_bn fixes)", "[mpi][train]") {
  const train::RunConfig config = toy_config(true, false);
  const Trained dp = train_on(world(), config, shared_dir("bn_dp"), 10);
  const std::string reference_dir = shared_dir("bn_one");
  if (world().is_root()) {
    const Trained one = train_on(train::self(), config, reference_dir, 10);
    CHECK(max_relative_difference(dp.weights, one.weights) > 1e-2);
  }
  world().barrier();
}

TEST_CASE("mpi: data-parallel training is deterministic, and an interrupted run resumes to the same bits", "[mpi][train]") {
  const train::RunConfig config = toy_config(true, false);
  const Trained a = train_on(world(), config, shared_dir("det_a"), 10);
  const Trained b = train_on(world(), config, shared_dir("det_b"), 10);
  CHECK(a.weights == b.weights);
  CHECK(a.losses == b.losses);
  // Rank 0 alone sees the signal at step 4: both ranks stop there, rank 0 saves, --resume ends
  // with the uninterrupted weights and log.
  const std::string dir = shared_dir("det_resume");
  const Trained cut = train_on(world(), config, dir, 10, false, 4);
  CHECK(cut.result.interrupted);
  const Trained resumed = train_on(world(), config, dir, 10, true);
  REQUIRE(resumed.result.finished);
  CHECK(resumed.weights == a.weights);
  CHECK(resumed.losses == a.losses);
}

TEST_CASE("mpi: sync_bn refuses batches with fewer samples than ranks", "[mpi][train]") {
  // 9 samples in batches of 4: the last batch has 1 sample for 2 ranks.
  const train::RunConfig config = toy_config(true, true);
  try {
    train_on(world(), config, shared_dir("sync_short"), 9);
    FAIL("no error");
  } catch (const std::runtime_error& e) {
    CHECK(std::string(e.what()).find("model.sync_bn: every rank needs samples of every batch") != std::string::npos);
  }
}

TEST_CASE("mpi: data-parallel training refuses a batch smaller than the rank count", "[mpi][train]") {
  // Batch 1 on 2 ranks: rank 0's shard would always be empty, its batch-norm statistics never move.
  train::RunConfig config = toy_config(true, false);
  config.train.batch = 1;
  try {
    train_on(world(), config, shared_dir("batch_one"), 10);
    FAIL("no error");
  } catch (const std::runtime_error& e) {
    CHECK(std::string(e.what()).find("train.batch: 1 samples per batch for 2 data-parallel ranks") != std::string::npos);
  }
}

TEST_CASE("mpi: the saved batch-norm statistics are the mean of every rank's", "[mpi][train]") {
  // 10 samples in batches of 3: shards of 1 and 2 samples, and a last batch of 1 that rank 0
  // gets none of. Each rank's statistics after the last step, before the epoch's end, are those
  // of its own shards; the checkpoint must hold their mean over the ranks, not rank 0's alone.
  train::RunConfig config = toy_config(true, false, 1);
  config.train.batch = 3;
  const std::string dir = shared_dir("bn_mean");
  test::ToySamples set({10, 24, 20, 7, test::ToyScenes::Invalid::top_rows, false});
  train::TrainOptions o;
  o.config = config;
  o.out_dir = dir;
  o.group = &world();
  std::vector<double> mine;  // this rank's running statistics after its last step
  o.after_step = [&](int64_t, fusion::FusionModel& model) {
    mine.clear();
    for (const auto& [name, b] : model.named_buffers())
      if (name.find("running_") != std::string::npos) mine.insert(mine.end(), b.data(), b.data() + b.numel());
  };
  const train::TrainResult result = train::train_model(o, all_of(set, 10), train::Subset{&set, {}});
  REQUIRE(result.finished);
  REQUIRE(!mine.empty());
  std::vector<double> mean = mine;
  world().allreduce_sum(mean.data(), static_cast<int64_t>(mean.size()));
  for (double& v : mean) v /= world().size();
  double spread = 0.0;  // how far this rank's own statistics are from the mean
  for (std::size_t i = 0; i < mine.size(); ++i) spread = std::max(spread, std::abs(mine[i] - mean[i]));
  CHECK(spread > 1e-4);  // the ranks' statistics differ: the mean is not any one rank's
  fusion::FusionModel saved(config.model);
  train::load_run_checkpoint(dir + "/last.safetensors", saved, nullptr, config.json);
  std::vector<double> stored;
  for (const auto& [name, b] : saved.named_buffers())
    if (name.find("running_") != std::string::npos) stored.insert(stored.end(), b.data(), b.data() + b.numel());
  REQUIRE(stored.size() == mean.size());
  double worst = 0.0;
  for (std::size_t i = 0; i < mean.size(); ++i)
    worst = std::max(worst, std::abs(stored[i] - mean[i]) / std::max(std::abs(mean[i]), 1e-3));
  CHECK(worst < 1e-6);
}

int main(int argc, char** argv) {
  train::MpiSession mpi(argc, argv);
  nn::set_num_threads(1);
  const int failed = Catch::Session().run(argc, argv);
  // Every rank's verdict counts: a failure on rank 1 alone fails the job too.
  const int any_failed = world().allreduce_max(failed > 0 ? 1 : 0);
  return any_failed ? 1 : 0;
}
