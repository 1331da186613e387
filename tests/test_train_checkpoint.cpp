// roadfuse eval and predict refuse a checkpoint holding NaN or infinite weights, naming the
// file and the tensor, before they read any data.
#include <catch2/catch.hpp>

#include "tests/run_roadfuse.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <string>

#include "fusion/model.h"
#include "nn/safetensors.h"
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
