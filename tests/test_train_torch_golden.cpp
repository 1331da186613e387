// Whole models against PyTorch: the fixtures in tests/data/torch/ were recorded by
// scripts/make_torch_fixtures.py (PyTorch 1.13, scripts/roadfuse_torch.py's modules with
// roadfuse's names, started from roadfuse's own initial weights). For every topology, and
// cross_add with Siamese streams (model.share_weights), with and without batch norm, roadfuse
// must give PyTorch's logits, BCE and Dice losses, every parameter gradient, and the state
// (parameters and running statistics) after 1 and 3 optimizer steps, and with batch norm the
// eval-mode logits from the running statistics.
//
// Tolerance: both sides compute in float32 but sum in different orders (PyTorch's convolutions
// vs our GEMM and direct kernels, BN statistics, loss reductions), so values agree to a few
// float32 ulps of the tensor's scale, not bit for bit. Each tensor is compared as
//   max |roadfuse - torch| <= kTolerance * max |torch|
// (the state after k steps as its change from the initial state, so that the tolerance is
// relative to the update, not to the weights). Measured on an AVX2 EPYC: logits, losses and
// gradients agree to <= 3e-6, the states after 1 and 3 steps to <= 1.2e-5 ("worst" prints it);
// kTolerance = 1e-4 leaves a factor ~8 for other CPUs and kernel paths, while each deliberate
// error below moves some tensor by > 1 (100 %). The fixtures' Adam uses eps = 1e-3 so that an
// update is a smooth function of its gradient (with 1e-8 a near-cancelling gradient element
// steps by +-lr on the last float32 digit of a sum), which also pins where eps is added.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "fusion/model.h"
#include "nn/ops.h"
#include "nn/optim.h"
#include "nn/safetensors.h"
#include "nn/threads.h"
#include "train/apply/models.h"
#include "train/core/checkpoint_io.h"
#include "train/core/config.h"
#include "tests/test_helpers.h"

using namespace roadfuse;
using roadfuse::test::relative_error;
namespace fs = std::filesystem;

namespace {

constexpr double kTolerance = 1e-4;

const std::string kFixtures = std::string(ROADFUSE_TEST_DATA) + "/torch";

const std::vector<std::string>& fixture_names() {
  static const std::vector<std::string> names = {
      "single", "single_bn", "early",     "early_bn",     "late",   "late_bn",
      "cross",  "cross_bn",  "cross_add", "cross_add_bn", "cross3", "cross3_bn",
      "attention", "attention_bn", "cross_add_siamese", "cross_add_siamese_bn"};
  return names;
}

// A deliberate error, to show the comparison catches it.
struct Mutation {
  std::vector<std::string> overrides;  // config overrides ("model.padding=\"zeros\"")
  float bn_momentum = -1.0f;           // >= 0: every BatchNorm2d's momentum
};

struct Fixture {
  std::string name;
  nn::SafetensorsFile file;
  nlohmann::json config;
  std::vector<std::string> state_names, param_names;
  const nn::Tensor& at(const std::string& key) const {
    const auto it = file.tensors.find(key);
    if (it == file.tensors.end()) FAIL(name << ": fixture has no tensor '" << key << "'");
    return it->second;
  }
};

Fixture load_fixture(const std::string& name) {
  Fixture f;
  f.name = name;
  f.file = nn::load_safetensors(kFixtures + "/" + name + ".safetensors");
  f.config = nlohmann::json::parse(f.file.metadata.at("config"));
  f.state_names = nlohmann::json::parse(f.file.metadata.at("state_names")).get<std::vector<std::string>>();
  f.param_names = nlohmann::json::parse(f.file.metadata.at("param_names")).get<std::vector<std::string>>();
  return f;
}

// Splits a packed vector into the model's tensors `names` (shapes from `reference`).
std::map<std::string, nn::Tensor> unpack(const nn::Tensor& packed, const std::vector<std::string>& names,
                                         const std::map<std::string, nn::Tensor>& reference) {
  std::map<std::string, nn::Tensor> out;
  int64_t offset = 0;
  for (const auto& name : names) {
    const auto it = reference.find(name);
    if (it == reference.end()) FAIL("fixture tensor '" << name << "' is not in the model");
    nn::Tensor t = nn::Tensor::zeros(it->second.shape());
    REQUIRE(offset + t.numel() <= packed.numel());
    std::copy(packed.data() + offset, packed.data() + offset + t.numel(), t.data());
    offset += t.numel();
    out.emplace(name, t);
  }
  REQUIRE(offset == packed.numel());
  return out;
}

// The worst relative error of each compared quantity.
using Errors = std::map<std::string, double>;

struct Comparison {
  Errors errors;
  void add(const std::string& what, double e) { errors[what] = e; }
  void add(const std::string& what, const nn::Tensor& ours, const nn::Tensor& theirs) {
    REQUIRE(ours.numel() == theirs.numel());
    add(what, relative_error(ours.data(), theirs.data(), static_cast<std::size_t>(ours.numel())));
  }
  double worst() const {
    double w = 0.0;
    for (const auto& [k, v] : errors) w = std::max(w, v);
    return w;
  }
  std::string worst_name() const {
    std::string name;
    double w = -1.0;
    for (const auto& [k, v] : errors)
      if (v > w) w = v, name = k;
    return name;
  }
};

// `tensors` by `names`, flattened and concatenated (the fixtures' packing).
nn::Tensor pack(const std::map<std::string, nn::Tensor>& tensors, const std::vector<std::string>& names) {
  int64_t total = 0;
  for (const auto& n : names) total += tensors.at(n).numel();
  nn::Tensor out = nn::Tensor::zeros({total});
  int64_t offset = 0;
  for (const auto& n : names) {
    const nn::Tensor& t = tensors.at(n);
    std::copy(t.data(), t.data() + t.numel(), out.data() + offset);
    offset += t.numel();
  }
  return out;
}

nn::Tensor packed_state(const fusion::FusionModel& model, const std::vector<std::string>& names) {
  return pack(model.state_dict(), names);
}

nn::Tensor packed_grads(const fusion::FusionModel& model, const std::vector<std::string>& names) {
  std::map<std::string, nn::Tensor> grads;
  for (const auto& [n, p] : model.named_parameters()) grads.emplace(n, p.grad_tensor());
  return pack(grads, names);
}

// The change of `state` from `init` (both packed).
nn::Tensor change(const nn::Tensor& state, const nn::Tensor& init) {
  nn::Tensor d = nn::Tensor::zeros({state.numel()});
  for (int64_t i = 0; i < state.numel(); ++i) d.data()[i] = state.data()[i] - init.data()[i];
  return d;
}

// Runs the fixture's protocol in roadfuse (see scripts/make_torch_fixtures.py) and compares.
Comparison compare(const Fixture& f, const Mutation& mutation = {}) {
  nlohmann::json config = f.config;
  for (const auto& o : mutation.overrides) train::apply_override(config, o);
  const train::RunConfig run = train::run_config(config, f.name + " (fixture config)");
  fusion::FusionModel model(run.model);
  if (mutation.bn_momentum >= 0.0f) {
    for (const auto& stream : model.streams()) {
      auto set = [&](fusion::ConvBlock& b) {
        if (b.bn1) b.bn1->momentum = mutation.bn_momentum;
        if (b.bn2) b.bn2->momentum = mutation.bn_momentum;
      };
      for (auto& b : stream->encoder().items) set(*b);
      set(stream->bottleneck());
      if (stream->has_decoder())
        for (auto& b : stream->decoder().items) set(*b);
    }
  }
  const auto reference = model.state_dict();
  // The fixture covers exactly the model's tensors.
  {
    std::vector<std::string> ours;
    for (const auto& [k, v] : reference) ours.push_back(k);
    std::vector<std::string> theirs = f.state_names;
    std::sort(theirs.begin(), theirs.end());
    if (ours != theirs)
      throw std::runtime_error(f.name + ": the fixture's tensors are not the model's");
  }
  const nn::Tensor& init_packed = f.at("init");
  const auto init = unpack(init_packed, f.state_names, reference);
  const nn::Tensor& input = f.at("input");
  const nn::Tensor& target = f.at("target");

  Comparison c;
  // roadfuse's own initialisation is what the fixture started from.
  c.add("init (roadfuse's initialisation)", packed_state(model, f.state_names), init_packed);

  auto reset = [&] {
    model.load_state_dict(init);
    model.train();
    model.zero_grad();
  };

  // Forward, losses and gradients from the initial state.
  const nn::Tensor& losses = f.at("loss");
  for (const std::string loss_name : {"bce", "dice"}) {
    reset();
    nn::Tensor logits = model.forward(input);
    nn::Tensor loss = loss_name == "bce" ? nn::binary_cross_entropy_with_logits(logits, target)
                                         : nn::soft_dice_loss(logits, target);
    if (loss_name == "bce") c.add("logits", logits, f.at("logits"));
    const float expected = losses.data()[loss_name == "bce" ? 0 : 1];
    c.add("loss." + loss_name, std::abs(double{loss.item()} - expected) / std::abs(expected));
    loss.backward();
    c.add("grad_" + loss_name, packed_grads(model, f.param_names), f.at("grad_" + loss_name));
  }

  // 1 and 3 optimizer steps of BCE + Dice from the initial state.
  const nlohmann::json optimizers = nlohmann::json::parse(f.file.metadata.at("optimizers"));
  const int steps = std::stoi(f.file.metadata.at("steps"));
  for (const auto& [opt_name, settings] : optimizers.items()) {
    nlohmann::json opt_config = config;
    for (const auto& [k, v] : settings.items()) opt_config["train"][k] = v;
    const train::RunConfig opt_run = train::run_config(opt_config, f.name + " (" + opt_name + ")");
    reset();
    auto optimizer = nn::make_optimizer(opt_run.train.optimizer, model.named_parameters());
    REQUIRE(optimizer->kind() == opt_name);
    const nn::Tensor& step_losses = f.at(opt_name + ".losses");
    for (int step = 1; step <= steps; ++step) {
      optimizer->zero_grad();
      nn::Tensor logits = model.forward(input);
      nn::Tensor loss = nn::add(nn::binary_cross_entropy_with_logits(logits, target),
                                nn::soft_dice_loss(logits, target));
      const float expected = step_losses.data()[step - 1];
      c.add(opt_name + ".loss" + std::to_string(step),
            std::abs(double{loss.item()} - expected) / std::abs(expected));
      loss.backward();
      optimizer->step();
      if (step == 1 || step == steps) {
        const std::string key = opt_name + ".step" + std::to_string(step);
        c.add(key + " (change from init)", change(packed_state(model, f.state_names), init_packed),
              change(f.at(key), init_packed));
      }
    }
    if (opt_name == "adam" && f.file.tensors.count("eval_logits")) {
      model.eval();
      c.add("eval_logits", model.forward(input), f.at("eval_logits"));
    }
  }
  return c;
}

struct OneThread {
  int previous = nn::num_threads();
  OneThread() { nn::set_num_threads(1); }
  ~OneThread() { nn::set_num_threads(previous); }
};

}  // namespace

TEST_CASE("every topology gives PyTorch's logits, losses, gradients and optimizer steps",
          "[torch]") {
  OneThread one;
  for (const auto& name : fixture_names()) {
    DYNAMIC_SECTION(name) {
      const Fixture f = load_fixture(name);
      const Comparison c = compare(f);
      for (const auto& [what, error] : c.errors) {
        INFO(name << ": " << what << ": relative error " << error);
        CHECK(error <= kTolerance);
      }
    }
  }
}

// train.conv_algorithm winograd: every 3x3 conv on Winograd F(4x4, 3x3), forward and both
// gradients, within the same tolerance (its error, about 1e-6 relative, nn/conv_winograd.h).
TEST_CASE("every topology gives PyTorch's numbers with the convs on Winograd", "[torch][winograd]") {
  OneThread one;
  Mutation winograd;
  winograd.overrides = {"train.conv_algorithm=\"winograd\""};
  for (const auto& name : fixture_names()) {
    DYNAMIC_SECTION(name) {
      const Comparison c = compare(load_fixture(name), winograd);
      for (const auto& [what, error] : c.errors) {
        INFO(name << ": " << what << ": relative error " << error);
        CHECK(error <= kTolerance);
      }
    }
  }
}

TEST_CASE("the PyTorch comparison is tight: the worst error over every fixture", "[torch]") {
  OneThread one;
  double worst = 0.0;
  std::string where;
  std::size_t compared = 0;
  for (const auto& name : fixture_names()) {
    const Comparison c = compare(load_fixture(name));
    compared += c.errors.size();
    if (c.worst() > worst) worst = c.worst(), where = name + ": " + c.worst_name();
  }
  std::printf("torch golden: %zu quantities compared, worst relative error %.3g (%s), tolerance %.0e\n",
              compared, worst, where.c_str(), kTolerance);
  CHECK(compared > 16 * 8);
  CHECK(worst <= kTolerance);
}

// Each deliberate error must move some compared tensor far beyond the tolerance: otherwise the
// fixtures would not pin that semantic.
TEST_CASE("a deliberate error fails the PyTorch comparison", "[torch]") {
  OneThread one;
  auto worst_with = [](const std::string& name, const Mutation& m) {
    return compare(load_fixture(name), m).worst();
  };
  SECTION("cross fusion reading its own skips instead of the other stream's") {
    CHECK(worst_with("cross", {{"model.skip_routing=[0,1]"}}) > 100 * kTolerance);
  }
  SECTION("3-input cross fusion with another routing") {
    CHECK(worst_with("cross3", {{"model.skip_routing=[1,2,0]"}}) > 100 * kTolerance);
  }
  SECTION("cross_add as plain cross (the own skip not added)") {
    CHECK(worst_with("cross_add", {{"model.topology=\"cross\""}}) > 100 * kTolerance);
  }
  SECTION("the wrong input padding mode") {
    CHECK(worst_with("single", {{"model.padding=\"zeros\""}}) > 100 * kTolerance);
    CHECK(worst_with("early", {{"model.padding=\"replicate\""}}) > 100 * kTolerance);
    CHECK(worst_with("late", {{"model.padding=\"reflect\""}}) > 100 * kTolerance);
  }
  SECTION("batch-norm momentum 0.2 instead of PyTorch's 0.1") {
    Mutation m;
    m.bn_momentum = 0.2f;
    CHECK(worst_with("single_bn", m) > 100 * kTolerance);
  }
  SECTION("Siamese streams read as untied ones, or the reverse") {
    // Not loadable either: one set of shared tensors and stems is not two streams' tensors.
    CHECK_THROWS(worst_with("cross_add_siamese", {{"model.share_weights=false"}}));
    CHECK_THROWS(worst_with("cross_add", {{"model.share_weights=true"}}));
  }
  SECTION("the attention gates without the channel attention's weights") {
    // Not loadable: the fixture's tensors then differ from the model's, which is an error.
    CHECK_THROWS(worst_with("attention", {{"model.attention.channel=false"}}));
  }
}

// A checkpoint written by PyTorch (scripts/roadfuse_torch.save, num_batches_tracked int64, Adam
// state with torch's names) of a model PyTorch initialised and trained: roadfuse loads it
// strictly, gives PyTorch's eval logits, and its optimizer state loads for --resume.
TEST_CASE("a PyTorch-written checkpoint loads, runs as in PyTorch and resumes", "[torch]") {
  OneThread one;
  const std::string dir = kFixtures + "/written";
  const std::string path = dir + "/last.safetensors";
  const nn::SafetensorsFile file = nn::load_safetensors(path);
  int int64_buffers = 0;
  for (const auto& [name, dtype] : file.dtypes)
    if (name.find("num_batches_tracked") != std::string::npos) {
      CHECK(dtype == "I64");
      CHECK(file.tensors.at(name).item() == 2.0f);  // two training forwards in PyTorch
      ++int64_buffers;
    }
  CHECK(int64_buffers == 20);

  train::LoadedModel m = train::load_model({"", path});
  CHECK(m.state.epoch == 1);
  CHECK(m.state.step == 2);
  const nn::SafetensorsFile expected = nn::load_safetensors(dir + "/expected.safetensors");
  m.model->eval();
  const nn::Tensor logits = m.model->forward(expected.tensors.at("input"));
  const nn::Tensor& theirs = expected.tensors.at("eval_logits");
  REQUIRE(logits.numel() == theirs.numel());
  CHECK(relative_error(logits.data(), theirs.data(), static_cast<std::size_t>(logits.numel())) <= kTolerance);

  // The optimizer file (Adam, torch's exp_avg / exp_avg_sq / step) restores for --resume.
  auto optimizer = nn::make_optimizer(m.run.train.optimizer, m.model->named_parameters());
  fusion::FusionModel again(m.run.model);
  const train::RunState state = train::load_run_checkpoint(path, again, optimizer.get(), m.run.json);
  CHECK(state.step == 2);
  CHECK(optimizer->steps() == 2);
  CHECK(optimizer->state().size() == 3 * m.model->named_parameters().size());
}

// Edits of the PyTorch-written file: each is refused with an error naming the tensor or field,
// and nothing is loaded.
TEST_CASE("a PyTorch-written checkpoint with a bad tensor or config is refused, naming it", "[torch]") {
  const std::string source = kFixtures + "/written/last.safetensors";
  const nn::SafetensorsFile file = nn::load_safetensors(source);
  const fs::path work = roadfuse::test::fresh_dir("torch_bad");
  auto write = [&](const std::string& name, const std::map<std::string, nn::Tensor>& tensors,
                   const std::map<std::string, std::string>& metadata) {
    std::map<std::string, std::string> meta = metadata;
    meta.erase("optimizer_file");  // the edited model file alone
    const std::string path = (work / name).string();
    nn::save_safetensors(path, tensors, meta);
    return path;
  };
  auto error_of = [](const std::string& path) -> std::string {
    try {
      train::load_model({"", path});
    } catch (const std::exception& e) {
      return e.what();
    }
    return "";
  };
  const std::string victim = "streams.adi.enc.1.conv2.weight";
  REQUIRE(file.tensors.count(victim));

  auto missing = file.tensors;
  missing.erase(victim);
  std::string e = error_of(write("missing.safetensors", missing, file.metadata));
  CHECK_THAT(e, Catch::Contains("missing") && Catch::Contains(victim));

  auto extra = file.tensors;
  extra.emplace("streams.rgb.enc.0.conv3.weight", nn::Tensor::zeros({2, 3, 3, 3}));
  e = error_of(write("extra.safetensors", extra, file.metadata));
  CHECK_THAT(e, Catch::Contains("unexpected") && Catch::Contains("streams.rgb.enc.0.conv3.weight"));

  auto misshaped = file.tensors;
  misshaped[victim] = nn::Tensor::zeros({1, 4, 3, 3});
  e = error_of(write("misshaped.safetensors", misshaped, file.metadata));
  CHECK_THAT(e, Catch::Contains("shape") && Catch::Contains(victim));

  // A stored config that cannot be rebuilt: the error names the config field.
  auto bad_config = file.metadata;
  nlohmann::json config = nlohmann::json::parse(bad_config.at("config"));
  config["model"]["topology"] = "crosss";
  bad_config["config"] = config.dump();
  e = error_of(write("bad_config.safetensors", file.tensors, bad_config));
  CHECK_THAT(e, Catch::Contains("model.topology") && Catch::Contains("crosss"));
  fs::remove_all(work);
}
