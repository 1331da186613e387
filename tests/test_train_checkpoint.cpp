// roadfuse eval and predict refuse a checkpoint holding NaN or infinite weights, naming the
// file and the tensor, before they read any data; Siamese checkpoints round-trip.
#include <catch2/catch.hpp>

#include "tests/run_roadfuse.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <map>
#include <string>
#include <tuple>

#include "fusion/model.h"
#include "nn/autograd.h"
#include "nn/rng.h"
#include "nn/safetensors.h"
#include "train/apply/models.h"
#include "train/core/checkpoint_io.h"
#include "train/core/config.h"
#include "tests/test_helpers.h"

using namespace roadfuse;
namespace fs = std::filesystem;

namespace {

using roadfuse::testing::Output;
using roadfuse::testing::run_roadfuse;

}  // namespace

TEST_CASE("train: eval and predict refuse a checkpoint with NaN or infinite weights",
          "[train][checkpoint][cli]") {
  const fs::path dir = roadfuse::test::fresh_dir("nan_ckpt");
  const train::RunConfig config = train::load_run_config(
      ROADFUSE_SOURCE_DIR "/configs/demo/early_rgb_adi.json", {"model.base=4", "model.depth=2"});
  fusion::FusionModel model(config.model);
  const std::string path = (dir / "best.safetensors").string();
  train::save_run_checkpoint(path, model, nullptr, config.json, train::RunState{});

  const std::string tensor = "streams.rgb_adi.enc.0.conv1.weight";
  const float bad = GENERATE(std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity());
  nn::SafetensorsFile file = nn::load_safetensors(path);
  REQUIRE(file.tensors.count(tensor) == 1);
  file.tensors.at(tensor).data()[3] = bad;
  nn::save_safetensors(path, file.tensors, file.metadata);
  const std::string value = std::isnan(bad) ? "NaN" : "+inf";

  const Output eval = run_roadfuse("eval '" + path + "' --out '" + (dir / "ev").string() + "'");
  INFO(eval.text);
  CHECK(eval.status != 0);
  CHECK_THAT(eval.text, Catch::Contains(path) && Catch::Contains("'" + tensor + "' holds " + value + " at index 3"));
  CHECK_FALSE(fs::exists(dir / "ev" / "metrics.json"));

  const Output predict = run_roadfuse("predict '" + path + "' --kitti '" + (dir / "no_kitti").string() +
                             "' --out '" + (dir / "pred").string() + "'");
  INFO(predict.text);
  CHECK(predict.status != 0);
  CHECK_THAT(predict.text, Catch::Contains(path) && Catch::Contains("'" + tensor + "' holds " + value));
  fs::remove_all(dir);
}

// Siamese streams (model.share_weights): the checkpoint holds each shared tensor once, under
// its one name, each stream's batch norm under the stream's, and a load rebuilds the same model
// (same forward). A checkpoint whose stored config predates the key is an unshared model and
// still loads; one whose streams share their batch norm is refused, naming the file.
TEST_CASE("train: a Siamese checkpoint round trip, and checkpoints without share_weights",
          "[train][checkpoint][siamese]") {
  const roadfuse::test::ScratchDir dir("siamese_ckpt");
  const train::RunConfig config = train::load_run_config(
      ROADFUSE_SOURCE_DIR "/configs/demo/cross_add_rgb_adi_siamese.json",
      {"model.base=4", "model.depth=2", "train.seed=3"});
  REQUIRE(config.model.share_weights);
  fusion::FusionModel model(config.model);
  // Weights and running statistics away from their initial values: a few training forwards.
  nn::Rng rng(8);
  const nn::Tensor x = roadfuse::test::random_tensor({2, 4, 12, 20}, rng);
  {
    nn::NoGradGuard no_grad;
    model.train();
    model.forward(x);
    for (auto& [name, p] : model.named_parameters())
      for (int64_t i = 0; i < p.numel(); ++i) p.data()[i] += 0.01f * rng.uniform(-1.0f, 1.0f);
  }
  const std::string path = dir / "best.safetensors";
  train::save_run_checkpoint(path, model, nullptr, config.json, train::RunState{});

  const nn::SafetensorsFile file = nn::load_safetensors(path);
  CHECK(file.tensors.size() == model.state_dict().size());
  CHECK(file.tensors.count("shared.enc.1.conv1.weight") == 1);
  CHECK(file.tensors.count("streams.rgb.stem.weight") == 1);
  CHECK(file.tensors.count("streams.adi.stem.weight") == 1);
  CHECK(file.tensors.count("streams.rgb.enc.1.bn1.running_mean") == 1);
  CHECK(file.tensors.count("streams.adi.enc.1.bn1.running_mean") == 1);
  for (const auto& [name, t] : file.tensors) {
    INFO(name);
    const bool norm = name.find(".bn1.") != std::string::npos || name.find(".bn2.") != std::string::npos;
    CHECK((name.find(".enc.1.") == std::string::npos || name.rfind(norm ? "streams." : "shared.", 0) == 0));
  }

  train::LoadedModel loaded = train::load_model({"", path});
  CHECK(loaded.model->plan().shared);
  CHECK(loaded.model->parameter_count() == model.parameter_count());
  model.eval();
  loaded.model->eval();
  nn::NoGradGuard no_grad;
  CHECK(roadfuse::test::max_abs_diff(model.forward(x), loaded.model->forward(x)) == 0.0);

  // The layout of Siamese checkpoints whose streams shared one batch norm per layer
  // ("shared.enc.1.bn1.running_mean", no streams.<name>...bn1): refused, naming the file.
  std::map<std::string, nn::Tensor> shared_norms;
  for (const auto& [name, t] : file.tensors) {
    const bool norm = name.find(".bn1.") != std::string::npos || name.find(".bn2.") != std::string::npos;
    if (!norm) shared_norms.emplace(name, t);
    else if (name.rfind("streams.rgb.", 0) == 0) shared_norms.emplace("shared." + name.substr(12), t);
  }
  REQUIRE(shared_norms.count("shared.enc.1.bn1.running_mean") == 1);
  const std::string shared_norms_path = dir / "shared_bn.safetensors";
  nn::save_safetensors(shared_norms_path, shared_norms, file.metadata);
  CHECK_THROWS_WITH(train::load_model({"", shared_norms_path}),
                    Catch::StartsWith(shared_norms_path + ": a Siamese checkpoint") &&
                        Catch::Contains("share one batch norm per layer") &&
                        Catch::Contains("train the config again"));

  // Without batch norm nothing is per stream but the stems: the names are the shared ones.
  const train::RunConfig plain_config = train::load_run_config(
      ROADFUSE_SOURCE_DIR "/configs/demo/cross_add_rgb_adi_siamese.json",
      {"model.base=4", "model.depth=2", "model.batch_norm=false"});
  fusion::FusionModel plain(plain_config.model);
  const std::string plain_path = dir / "plain.safetensors";
  train::save_run_checkpoint(plain_path, plain, nullptr, plain_config.json, train::RunState{});
  for (const auto& [name, t] : nn::load_safetensors(plain_path).tensors) {
    INFO(name);
    CHECK((name.rfind("shared.", 0) == 0 || name.rfind("head.", 0) == 0 ||
           name.find(".stem.") != std::string::npos));
  }
  CHECK(train::load_model({"", plain_path}).model->parameter_count() == plain.parameter_count());

  // A shared checkpoint is no unshared model, and the other way round: refused, naming the key.
  const train::RunConfig unshared_config = train::load_run_config(
      ROADFUSE_SOURCE_DIR "/configs/demo/cross_add_rgb_adi.json", {"model.base=4", "model.depth=2"});
  fusion::FusionModel unshared(unshared_config.model);
  CHECK_THROWS_WITH(train::load_run_checkpoint(path, unshared, nullptr, unshared_config.json),
                    Catch::Contains("different architecture") && Catch::Contains("share_weights"));

  // A stored config without the key (a checkpoint from before it) is the unshared model.
  nlohmann::json old = unshared_config.json;
  old["model"].erase("share_weights");
  const std::string old_path = dir / "old.safetensors";
  train::save_run_checkpoint(old_path, unshared, nullptr, old, train::RunState{});
  train::LoadedModel old_model = train::load_model({"", old_path});
  CHECK_FALSE(old_model.model->plan().shared);
  CHECK(old_model.model->state_dict().count("streams.rgb.enc.0.conv1.weight") == 1);
}

TEST_CASE("train: a checkpoint with a negative variance or counter is refused at load, naming the tensor",
          "[train][checkpoint][cli]") {
  const fs::path dir = roadfuse::test::fresh_dir("train_bad_stats");
  const train::RunConfig config = train::load_run_config(
      ROADFUSE_SOURCE_DIR "/configs/demo/early_rgb_adi.json",
      {"model.base=4", "model.depth=2", "model.batch_norm=true"});
  fusion::FusionModel model(config.model);
  const std::string path = (dir / "best.safetensors").string();
  train::save_run_checkpoint(path, model, nullptr, config.json, train::RunState{});
  const auto [tensor, value, why] = GENERATE(
      std::make_tuple(std::string("streams.rgb_adi.enc.0.bn1.running_var"), -1.0f, std::string("a variance is never negative")),
      std::make_tuple(std::string("streams.rgb_adi.enc.1.bn2.num_batches_tracked"), -3.0f, std::string("a counter")),
      std::make_tuple(std::string("streams.rgb_adi.enc.1.bn2.num_batches_tracked"), 2.5f, std::string("a counter")));
  nn::SafetensorsFile file = nn::load_safetensors(path);
  REQUIRE(file.tensors.count(tensor) == 1);
  file.tensors.at(tensor).data()[0] = value;
  nn::save_safetensors(path, file.tensors, file.metadata);

  CHECK_THROWS_WITH(train::load_model({"", path}),
                    Catch::Contains(path) && Catch::Contains("'" + tensor + "'") && Catch::Contains(why));
  const Output eval = run_roadfuse("eval '" + path + "' --out '" + (dir / "ev").string() + "'");
  INFO(eval.text);
  CHECK(eval.status != 0);
  CHECK_THAT(eval.text, Catch::Contains(path) && Catch::Contains("'" + tensor + "' holds"));
  CHECK_FALSE(fs::exists(dir / "ev" / "metrics.json"));
  const Output predict = run_roadfuse("predict '" + path + "' --kitti '" ROADFUSE_TEST_DATA "/kitti' --split training --out '" +
                                      (dir / "pred").string() + "'");
  INFO(predict.text);
  CHECK(predict.status != 0);
  CHECK_THAT(predict.text, Catch::Contains(path) && Catch::Contains("'" + tensor + "' holds"));
  fs::remove_all(dir);
}

TEST_CASE("train: predict refuses the logits of finite but impossible weights, naming frame and layer",
          "[train][checkpoint][cli]") {
  const fs::path dir = roadfuse::test::fresh_dir("train_huge_ckpt");
  const train::RunConfig config = train::load_run_config(
      ROADFUSE_SOURCE_DIR "/configs/demo/early_rgb_adi.json", {"model.base=4", "model.depth=2"});
  fusion::FusionModel model(config.model);
  const std::string path = (dir / "best.safetensors").string();
  train::save_run_checkpoint(path, model, nullptr, config.json, train::RunState{});
  const std::string predict = "predict '" + path + "' --kitti '" ROADFUSE_TEST_DATA "/kitti' --split training --out '";
  const Output fine = run_roadfuse(predict + (dir / "ok").string() + "'");
  INFO(fine.text);
  REQUIRE(fine.status == 0);

  nn::SafetensorsFile file = nn::load_safetensors(path);
  nn::Tensor& w = file.tensors.at("streams.rgb_adi.enc.0.conv1.weight");
  for (int64_t i = 0; i < w.numel(); ++i) w.data()[i] = i % 2 ? -3e38f : 3e38f;
  nn::save_safetensors(path, file.tensors, file.metadata);
  const Output bad = run_roadfuse(predict + (dir / "bad").string() + "'");
  INFO(bad.text);
  CHECK(bad.status != 0);
  CHECK_THAT(bad.text, Catch::Contains("frame um_000000") &&
                           Catch::Contains("first layer whose output is not finite is streams.rgb_adi.enc.0.conv1"));
  CHECK_FALSE(fs::exists(dir / "bad" / "um_road_000000.png"));
  fs::remove_all(dir);
}
