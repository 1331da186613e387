// roadfuse eval and predict refuse a checkpoint holding NaN or infinite weights, naming the
// file and the tensor, before they read any data.
#include <catch2/catch.hpp>

#include "tests/run_roadfuse.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <string>
#include <tuple>

#include "fusion/model.h"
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
