// The "same run?" checks of train/runs.h: first_difference on in-memory JSON, check_same_run on
// resolved configs, and run_training refusing (or letting through) a run folder whose stored
// config differs, before it reads any data.
#include <catch2/catch.hpp>

#include <nlohmann/json.hpp>

#include <filesystem>
#include <string>
#include <vector>

#include "fusion/model.h"
#include "nn/atomic_file.h"
#include "train/core/checkpoint_io.h"
#include "train/core/config.h"
#include "train/runs/runs.h"
#include "tests/test_helpers.h"

using namespace roadfuse;
using nlohmann::json;
using roadfuse::test::ScratchDir;

namespace {

std::string difference(const json& there, const json& now, const std::vector<std::string>& ignored = {}) {
  std::string out;
  train::first_difference(there, now, "data", ignored, out);
  return out;
}

// The message check_same_run throws ("" when it does not).
std::string same_run_error(const json& stored, const json& config) {
  try {
    train::check_same_run(stored, "stored.json", config, "runs/x");
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

// A small resolved config (the defaults with a tiny model); every key is there.
json resolved_config() {
  json c = train::default_config();
  c["model"]["depth"] = 2;
  c["model"]["base"] = 2;
  c["data"]["height"] = 16;
  c["data"]["width"] = 24;
  return train::run_config(c, "test config").json;
}

}  // namespace

TEST_CASE("train: first_difference names the first key that differs", "[train][runs]") {
  const json a = {{"height", 32}, {"lidar", {{"adi_scale", "log"}, {"resolution", "full"}}}, {"root", "ds"}};
  CHECK(difference(a, a).empty());

  json b = a;
  b["lidar"]["adi_scale"] = "linear";
  CHECK(difference(a, b) == R"(data.lidar.adi_scale: "log" there, "linear" now)");

  // Keys on one side only, both ways.
  json added = a;
  added["width"] = 96;
  CHECK(difference(a, added) == "data.width: absent there, 96 now");
  CHECK(difference(added, a) == "data.width: 96 there, absent now");
  json nested = a;
  nested["lidar"].erase("resolution");
  CHECK(difference(a, nested) == R"(data.lidar.resolution: "full" there, absent now)");

  // An object against a value, and arrays compared whole (a reordered list is another list).
  json flat = a;
  flat["lidar"] = 3;
  CHECK(difference(a, flat) == R"(data.lidar: {"adi_scale":"log","resolution":"full"} there, 3 now)");
  const json inputs = {{"inputs", {"rgb", "adi"}}};
  CHECK(difference(inputs, {{"inputs", {"adi", "rgb"}}}) == R"(data.inputs: ["rgb","adi"] there, ["adi","rgb"] now)");
  CHECK(difference(inputs, {{"inputs", {"rgb"}}}) == R"(data.inputs: ["rgb","adi"] there, ["rgb"] now)");
  CHECK(difference(inputs, inputs).empty());

  // Only the first difference, in the order of `now`'s keys.
  json two = a;
  two["height"] = 64;
  two["root"] = "elsewhere";
  CHECK(difference(a, two) == R"(data.height: 32 there, 64 now)");

  // Ignored keys are full paths: data.root is left out, a "root" deeper down is not; an ignored
  // key may also be on one side only.
  CHECK(difference(a, {{"height", 32}, {"lidar", a["lidar"]}, {"root", "moved"}}, {"data.root"}).empty());
  CHECK(difference(added, a, {"data.width"}).empty());
  CHECK(difference(a, added, {"data.width"}).empty());
  json deeper = a;
  deeper["lidar"]["root"] = "x";
  CHECK(difference(a, deeper, {"data.root"}) == R"(data.lidar.root: absent there, "x" now)");
  CHECK(difference(a, two, {"data.root"}) == "data.height: 32 there, 64 now");

  // A walk that finds a difference already written leaves it.
  std::string out = "data.earlier: 1 there, 2 now";
  train::first_difference(a, b, "data", {}, out);
  CHECK(out == "data.earlier: 1 there, 2 now");
}

TEST_CASE("train: check_same_run refuses another data or train config, naming the key", "[train][runs]") {
  const json config = resolved_config();
  CHECK(same_run_error(config, config).empty());

  SECTION("a changed data key is refused, naming it and both values") {
    json stored = config;
    stored["data"]["lidar"]["adi_scale"] = stored["data"]["lidar"]["adi_scale"] == "log" ? "linear" : "log";
    const std::string e = same_run_error(stored, config);
    CHECK_THAT(e, Catch::StartsWith("runs/x: holds a run trained with another data config (data.lidar.adi_scale: "));
    CHECK_THAT(e, Catch::Contains(stored["data"]["lidar"]["adi_scale"].dump() + " there, " +
                                  config["data"]["lidar"]["adi_scale"].dump() + " now"));
    stored = config;
    stored["data"]["height"] = 32;
    CHECK_THAT(same_run_error(stored, config), Catch::Contains("(data.height: 32 there, 16 now)"));
    stored = config;
    stored["data"]["inputs"] = {"rgb", "adi"};
    CHECK_THAT(same_run_error(stored, config), Catch::Contains(R"((data.inputs: ["rgb","adi"] there, ["rgb"] now))"));
  }

  SECTION("data.root and data.cache_dir may differ: a dataset or cache may move") {
    json stored = config;
    stored["data"]["root"] = "/somewhere/else";
    stored["data"]["cache_dir"] = "/another/cache";
    CHECK(same_run_error(stored, config).empty());
    stored["data"]["width"] = 48;  // but nothing else
    CHECK_THAT(same_run_error(stored, config), Catch::Contains("(data.width: 48 there, 24 now)"));
  }

  SECTION("a changed train key is refused, naming it") {
    json stored = config;
    stored["train"]["epochs"] = config["train"]["epochs"].get<int>() + 15;
    const std::string e = same_run_error(stored, config);
    CHECK_THAT(e, Catch::StartsWith("runs/x: holds a run trained with another train config (train.epochs: " +
                                    stored["train"]["epochs"].dump() + " there, " +
                                    config["train"]["epochs"].dump() + " now)"));
    stored = config;
    stored["train"]["lr"] = 0.5;
    CHECK_THAT(same_run_error(stored, config), Catch::Contains("another train config (train.lr: 0.5 there, "));
  }

  SECTION("train.threads and train.log_every may differ: how a run runs, not what it trains") {
    json stored = config;
    stored["train"]["threads"] = 7;
    stored["train"]["log_every"] = 3;
    CHECK(same_run_error(stored, config).empty());
    stored["train"]["seed"] = 5;  // but nothing else
    CHECK_THAT(same_run_error(stored, config), Catch::Contains("another train config (train.seed: 5 there, "));
  }

  SECTION("the data section is checked before the train section") {
    json stored = config;
    stored["train"]["epochs"] = 99;
    stored["data"]["height"] = 32;
    CHECK_THAT(same_run_error(stored, config), Catch::Contains("another data config (data.height"));
  }

  SECTION("the eval section is not compared") {
    json stored = config;
    stored["eval"]["pictures"] = config["eval"]["pictures"].get<int>() + 3;
    CHECK(same_run_error(stored, config).empty());
  }

  SECTION("a key the stored config predates counts at its default") {
    json stored = config;
    stored["train"].erase("epochs");  // resolved_config() keeps the default
    stored["data"]["lidar"].erase("adi_scale");
    CHECK(same_run_error(stored, config).empty());
    json config_off_default = config;
    config_off_default["train"]["epochs"] = config["train"]["epochs"].get<int>() + 1;
    CHECK_THAT(same_run_error(stored, config_off_default), Catch::Contains("(train.epochs: "));
  }

  SECTION("a stored config that is not valid is an error naming where it came from") {
    json stored = config;
    stored["train"]["epochs"] = "many";
    CHECK_THAT(same_run_error(stored, config), Catch::Contains("stored.json"));
  }
}

TEST_CASE("train: run_training checks a run folder's stored config before it reads data", "[train][runs]") {
  const train::RunConfig config = train::run_config(resolved_config(), "test config");
  const train::Dataset no_data;  // the checks come first: an allowed folder reaches the fold check
  auto error_of = [&](const std::string& dir, bool resume) -> std::string {
    try {
      train::run_training(config, no_data, 0, dir, resume, "test");
    } catch (const std::exception& e) {
      return e.what();
    }
    return "";
  };
  const std::string reached_training = "--fold 0: the config has 0 folds";

  SECTION("a finished run (metrics.json)") {
    ScratchDir dir("train_runs_finished");
    const std::string metrics = dir / "metrics.json";
    auto finished_with = [&](const json& stored) {
      const std::string text = json{{"config", stored}, {"test", json::object()}}.dump(2);
      nn::write_file_atomic(metrics, text);
      return text;
    };
    json stored = config.json;
    stored["data"]["lidar"]["adi_scale"] = stored["data"]["lidar"]["adi_scale"] == "log" ? "linear" : "log";
    const std::string text = finished_with(stored);
    CHECK_THAT(error_of(dir.path.string(), true),
               Catch::StartsWith(dir.path.string() + ": holds a run trained with another data config (data.lidar.adi_scale: "));
    CHECK(nn::read_file(metrics) == text);  // refused, nothing changed
    // Without --resume any other config is refused, before the same-run check.
    CHECK_THAT(error_of(dir.path.string(), false), Catch::Contains("holds a finished run of a different config"));

    stored = config.json;
    stored["train"]["epochs"] = config.json["train"]["epochs"].get<int>() + 15;
    finished_with(stored);
    CHECK_THAT(error_of(dir.path.string(), true), Catch::Contains("another train config (train.epochs: "));

    stored = config.json;
    stored["data"]["root"] = "/moved/dataset";
    stored["data"]["cache_dir"] = "/moved/cache";
    stored["train"]["threads"] = 3;
    stored["train"]["log_every"] = 2;
    finished_with(stored);
    CHECK_THAT(error_of(dir.path.string(), true), Catch::StartsWith(reached_training));
  }

  SECTION("an unfinished run (last.safetensors)") {
    ScratchDir dir("train_runs_unfinished");
    const std::string last = dir / "last.safetensors";
    auto checkpoint_with = [&](const json& stored) {
      fusion::FusionModel model(config.model);
      train::save_run_checkpoint(last, model, nullptr, stored, train::RunState{});
    };
    json stored = config.json;
    stored["data"]["height"] = 32;
    checkpoint_with(stored);
    CHECK_THAT(error_of(dir.path.string(), true),
               Catch::StartsWith(dir.path.string() + ": holds a run trained with another data config (data.height: 32 there, 16 now)"));
    CHECK_THAT(error_of(dir.path.string(), false), Catch::Contains("holds an unfinished run; continue it with --resume"));

    stored = config.json;
    stored["train"]["lr"] = 0.25;
    checkpoint_with(stored);
    CHECK_THAT(error_of(dir.path.string(), true), Catch::Contains("another train config (train.lr: 0.25 there, "));

    stored = config.json;
    stored["data"]["root"] = "/moved/dataset";
    stored["train"]["threads"] = 3;
    stored["train"]["log_every"] = 2;
    checkpoint_with(stored);
    CHECK_THAT(error_of(dir.path.string(), true), Catch::StartsWith(reached_training));
  }
}
