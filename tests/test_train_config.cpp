#include <catch2/catch.hpp>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "data/cache.h"
#include "fusion/model.h"
#include "fusion/summary.h"
#include "nn/atomic_file.h"
#include "nn/precision.h"
#include "data/splits.h"
#include "train/core/config.h"
#include "tests/test_helpers.h"

using namespace roadfuse::train;
using roadfuse::fusion::FusionModel;
using roadfuse::fusion::summarize;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

using roadfuse::test::ScratchDir;

// The message of the exception `f` throws ("" when it does not throw).
template <class F>
std::string error_of(F f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

std::vector<std::string> config_files(const std::string& folder) {
  std::vector<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(folder))
    if (e.path().extension() == ".json") out.push_back(e.path().string());
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

TEST_CASE("config: config inheritance deep-merges and fills every default", "[train][config]") {
  ScratchDir dir("train_config");
  dir.write("base.json", R"({"data": {"inputs": ["rgb", "adi"], "augment": {"copies": 4}},
                            "model": {"topology": "late", "base": 32}})");
  std::string child = dir.write("sub/child.json",
                                R"({"base": "../base.json",
                                    "data": {"augment": {"mirror": false}},
                                    "model": {"base": 8}})");
  json c = load_config(child);
  CHECK(c["model"]["base"] == 8);                 // child overrides
  CHECK(c["model"]["topology"] == "late");        // inherited
  CHECK(c["data"]["augment"]["copies"] == 4);     // deep merge keeps the sibling
  CHECK(c["data"]["augment"]["mirror"] == false);
  CHECK(c["data"]["augment"]["mode"] == "offline");  // default
  CHECK(c["train"]["lr"].get<double>() == Approx(1e-4));
  CHECK(c["train"]["betas"] == json::array({0.9, 0.999}));
  CHECK(c["eval"]["pictures"] == 8);
  CHECK_FALSE(c.contains("base"));
  // The resolved config has exactly the schema's keys.
  json defaults = default_config();
  for (const auto& [section, keys] : defaults.items())
    for (const auto& [key, v] : keys.items())
      // data.view and data.bev are recorded only when they differ from their defaults.
      if (!(section == "data" && (key == "view" || key == "bev"))) CHECK(c[section].contains(key));
  CHECK(c.size() == defaults.size());
}

TEST_CASE("config: arrays are replaced, not merged, by inheritance", "[train][config]") {
  ScratchDir dir("train_config");
  dir.write("base.json", R"({"data": {"inputs": ["rgb", "adi", "alt"]}, "model": {"topology": "early"}})");
  std::string child = dir.write("child.json", R"({"base": "base.json", "data": {"inputs": ["alt"]}})");
  CHECK(load_config(child)["data"]["inputs"] == json::array({"alt"}));
}

TEST_CASE("config: --set overrides parse JSON and fall back to strings", "[train][config]") {
  ScratchDir dir("train_config");
  std::string path = dir.write("c.json", R"({"model": {"topology": "single"}})");
  json c = load_config(path, {"model.base=32", "data.root=/data/kitti", "train.lr=1e-3",
                              "model.batch_norm=true", "data.inputs=[\"alt\"]",
                              "data.augment={\"copies\": 3}"});
  CHECK(c["model"]["base"] == 32);
  CHECK(c["data"]["root"] == "/data/kitti");
  CHECK(c["train"]["lr"].get<double>() == Approx(1e-3));
  CHECK(c["model"]["batch_norm"] == true);
  CHECK(c["data"]["inputs"] == json::array({"alt"}));
  CHECK(c["data"]["augment"]["copies"] == 3);
  CHECK(c["data"]["augment"]["mirror"] == true);  // a section override merges
  // Later overrides win.
  CHECK(load_config(path, {"model.base=32", "model.base=4"})["model"]["base"] == 4);
}

TEST_CASE("config: unknown keys are rejected naming the file, the path and a suggestion",
          "[train][config]") {
  ScratchDir dir("train_config");
  std::string path = dir.write("typo.json", R"({"model": {"topologyy": "early"}})");
  CHECK(error_of([&] { load_config(path); }) ==
        path + ": model.topologyy: unknown key (did you mean model.topology?)");
  std::string section = dir.write("section.json", R"({"modle": {}})");
  CHECK(error_of([&] { load_config(section); }) ==
        section + ": modle: unknown key (did you mean model?)");
  // A key of another section is pointed to.
  std::string moved = dir.write("moved.json", R"({"data": {"lr": 0.1}})");
  CHECK(error_of([&] { load_config(moved); }) ==
        moved + ": data.lr: unknown key (did you mean train.lr?)");
  std::string far = dir.write("far.json", R"({"train": {"zzzzzz": 1}})");
  CHECK(error_of([&] { load_config(far); }) == far + ": train.zzzzzz: unknown key");
}

TEST_CASE("config: wrong types are rejected with the expected and the actual type",
          "[train][config]") {
  ScratchDir dir("train_config");
  std::string lr = dir.write("lr.json", R"({"train": {"lr": "fast"}})");
  CHECK(error_of([&] { load_config(lr); }) ==
        lr + ": train.lr: expected a number, got string \"fast\"");
  std::string base = dir.write("base.json", R"({"model": {"base": 8.5}})");
  CHECK(error_of([&] { load_config(base); }) ==
        base + ": model.base: expected an integer, got number 8.5");
  std::string bn = dir.write("bn.json", R"({"model": {"batch_norm": 1}})");
  CHECK(error_of([&] { load_config(bn); }) ==
        bn + ": model.batch_norm: expected a boolean, got integer 1");
  std::string betas = dir.write("betas.json", R"({"train": {"betas": [0.9]}})");
  CHECK(error_of([&] { load_config(betas); }) ==
        betas + ": train.betas: expected an array of 2 numbers, got array [0.9]");
  std::string section = dir.write("section.json", R"({"train": 3})");
  CHECK(error_of([&] { load_config(section); }) ==
        section + ": train: expected an object, got integer 3");
  std::string choice = dir.write("choice.json", R"({"train": {"optimizer": "adamm"}})");
  CHECK(error_of([&] { load_config(choice); }) ==
        choice + ": train.optimizer: unknown value \"adamm\" (expected one of \"adam\", \"adamw\", "
                 "\"sgd\"); did you mean \"adam\"?");
  // An --set value is typed the same way and named by the override.
  std::string ok = dir.write("ok.json", "{}");
  CHECK(error_of([&] { load_config(ok, {"train.lr=fast"}); }) ==
        "--set train.lr=fast: train.lr: expected a number, got string \"fast\"");
}

TEST_CASE("config: impossible combinations are rejected", "[train][config]") {
  ScratchDir dir("train_config");
  auto err = [&](const std::string& text) {
    std::string path = dir.write("c.json", text);
    std::string e = error_of([&] { load_config(path); });
    REQUIRE(e.rfind(path + ": ", 0) == 0);  // names the file
    return e.substr(path.size() + 2);
  };
  CHECK(err(R"({"data": {"inputs": ["rgb"]}, "model": {"topology": "cross"}})") ==
        "model.topology: \"cross\" fuses one stream per input and needs at least two, "
        "data.inputs has 1 (\"rgb\")");
  CHECK(err(R"({"data": {"inputs": ["rgb"]}, "model": {"topology": "late"}})")
            .rfind("model.topology: \"late\" fuses one stream per input", 0) == 0);
  CHECK(err(R"({"data": {"inputs": ["rgb", "alt"]}, "model": {"topology": "single"}})")
            .rfind("model.topology: \"single\" takes exactly one input, data.inputs has 2", 0) == 0);
  CHECK(err(R"({"data": {"inputs": ["rgb", "lidar"]}})") ==
        "data.inputs[1]: unknown modality \"lidar\" (expected one of \"rgb\", \"alt\", \"adi\", "
        "\"depth\", \"intensity\", \"lidar_bev\")");
  CHECK(err(R"({"data": {"inputs": ["rgb", "aid"]}})").find("did you mean \"adi\"?") !=
        std::string::npos);
  CHECK(err(R"({"data": {"inputs": ["rgb", "rgb"]}})") ==
        "data.inputs[1]: \"rgb\" is listed twice");
  CHECK(err(R"({"data": {"inputs": []}})").rfind("data.inputs: needs at least one modality", 0) == 0);
  CHECK(err(R"({"model": {"depth": 0}})") == "model.depth: must be in [1, 6], got 0");
  CHECK(err(R"({"model": {"depth": 9}})") == "model.depth: must be in [1, 6], got 9");
  CHECK(err(R"({"model": {"base": 0}})") == "model.base: must be in [1, 512], got 0");
  CHECK(err(R"({"data": {"height": 0}})") == "data.height: must be in [1, 8192], got 0");
  CHECK(err(R"({"data": {"width": -3}})") == "data.width: must be in [1, 8192], got -3");
  CHECK(err(R"({"train": {"lr": 0}})") == "train.lr: must be > 0, got 0");
  CHECK(err(R"({"model": {"dropout": 1.0}})") == "model.dropout: must be in [0, 1), got 1.0");
  CHECK(err(R"({"data": {"inputs": ["rgb", "adi"]},
                "model": {"topology": "cross", "skip_routing": [1]}})") ==
        "model.skip_routing: expected 2 entries (one per input), got 1");
  CHECK(err(R"({"data": {"inputs": ["rgb", "adi"]},
                "model": {"topology": "cross", "skip_routing": [1, 2]}})") ==
        "model.skip_routing[1]: stream index must be in [0, 1], got 2");
  CHECK(err(R"({"data": {"inputs": ["rgb", "adi"]},
                "model": {"topology": "late", "skip_routing": [1, 0]}})")
            .rfind("model.skip_routing: only used by the \"cross\" and \"cross_add\"", 0) == 0);
  CHECK(err(R"({"model": {"skip_routing": ["a"]}})") ==
        "model.skip_routing[0]: expected an integer, got string \"a\"");
}

TEST_CASE("config: inheritance problems name the files", "[train][config]") {
  ScratchDir dir("train_config");
  std::string a = dir.write("a.json", R"({"base": "b.json"})");
  std::string b = dir.write("b.json", R"({"base": "a.json"})");
  std::string e = error_of([&] { load_config(a); });
  CHECK(e.find("inheritance cycle") != std::string::npos);
  CHECK(e.find("a.json -> ") != std::string::npos);
  CHECK(e.find("b.json -> ") != std::string::npos);
  std::string self = dir.write("self.json", R"({"base": "./self.json"})");
  CHECK(error_of([&] { load_config(self); }).find("inheritance cycle") != std::string::npos);

  std::string missing = dir.write("missing.json", R"({"base": "../nowhere/base.json"})");
  e = error_of([&] { load_config(missing); });
  CHECK(e.rfind(missing + ": base: cannot find \"../nowhere/base.json\"", 0) == 0);

  // An error in a base file names the base file.
  std::string bad_base = dir.write("bad_base.json", R"({"train": {"epochs": "many"}})");
  std::string child = dir.write("child.json", R"({"base": "bad_base.json"})");
  CHECK(error_of([&] { load_config(child); }) ==
        bad_base + ": train.epochs: expected an integer, got string \"many\"");

  std::string not_json = dir.write("broken.json", R"({"model": )");
  CHECK(error_of([&] { load_config(not_json); }).rfind(not_json + ": invalid JSON", 0) == 0);
  CHECK(error_of([&] { load_config((dir.path / "absent.json").string()); }) ==
        (dir.path / "absent.json").string() + ": no such config file");
}

TEST_CASE("config: --set on an unknown path is rejected with a suggestion", "[train][config]") {
  ScratchDir dir("train_config");
  std::string path = dir.write("c.json", "{}");
  CHECK(error_of([&] { load_config(path, {"model.bsae=32"}); }) ==
        "--set model.bsae=32: model.bsae: unknown key (did you mean model.base?)");
  CHECK(error_of([&] { load_config(path, {"trian.lr=1"}); }) ==
        "--set trian.lr=1: trian: unknown key (did you mean train?)");
  CHECK(error_of([&] { load_config(path, {"model.base.x=1"}); }) ==
        "--set model.base.x=1: model.base is a value, not a section");
  CHECK(error_of([&] { load_config(path, {"model.base"}); }) ==
        "--set model.base: expected KEY=VALUE, e.g. --set model.base=32");
}

TEST_CASE("config: resolved configs round-trip through a file and validate_config",
          "[train][config]") {
  ScratchDir dir("train_config");
  std::string path = dir.write("c.json", R"({"data": {"inputs": ["rgb", "alt"]},
                                             "model": {"topology": "cross_add", "base": 4}})");
  json c = load_config(path);
  std::string out = (dir.path / "run" / "config.resolved.json").string();
  fs::create_directories(dir.path / "run");
  write_resolved_config(out, c);
  std::string text = roadfuse::nn::read_file(out);
  CHECK(text.back() == '\n');
  CHECK(text.find("\n  \"data\": {") != std::string::npos);  // pretty, 2-space indent
  CHECK(json::parse(text) == c);
  CHECK(load_config(out) == c);               // a resolved config is itself a valid config
  CHECK(validate_config(c, "checkpoint metadata") == c);
  json partial = {{"model", {{"topology", "single"}}}};
  CHECK(validate_config(partial, "meta")["model"]["base"] == 16);
  json broken = c;
  broken["model"]["topologyy"] = "early";
  CHECK(error_of([&] { validate_config(broken, "ckpt.safetensors metadata"); }) ==
        "ckpt.safetensors metadata: model.topologyy: unknown key (did you mean model.topology?)");
}

TEST_CASE("config: edit distance", "[train][config]") {
  CHECK(edit_distance("", "") == 0);
  CHECK(edit_distance("topology", "topologyy") == 1);
  CHECK(edit_distance("kitten", "sitting") == 3);
  CHECK(edit_distance("abc", "") == 3);
  CHECK(edit_distance("aid", "adi") == 1);  // a transposition
}

TEST_CASE("config: the thesis grid expands to exactly the thesis configs", "[train][config]") {
  const std::string root = ROADFUSE_SOURCE_DIR "/configs/";
  for (const std::string folder : {"thesis", "demo"}) {
    std::vector<GridRun> runs = load_grid(root + folder + "/grid.json");
    std::vector<std::string> expected_names;
    for (const std::string t : {"single", "early", "late", "cross"}) {
      if (t == "single") {
        for (const std::string m : {"rgb", "adi", "alt"}) expected_names.push_back(t + "_" + m);
        continue;
      }
      for (const std::string combo : {"rgb_adi", "rgb_alt", "adi_alt", "rgb_adi_alt"})
        expected_names.push_back(t + "_" + combo);
    }
    std::vector<std::string> names;
    for (const auto& r : runs) names.push_back(r.name);
    if (folder == "demo") {
      expected_names.push_back("cross_add_rgb_adi");
      expected_names.push_back("cross_add_rgb_adi_siamese");  // Siamese streams (issue 34)
    }
    // Attention fusion (issue 15): extra rows after Table 4.1's, in both grids.
    expected_names.push_back("attention_rgb_adi");
    expected_names.push_back("attention_rgb_adi_alt");
    CHECK(names == expected_names);
    // Each grid run is the same resolved config as the row's own file.
    for (const auto& r : runs) {
      std::string file = root + folder + "/" + r.name + ".json";
      REQUIRE(fs::exists(file));  // every row has its file
      INFO(file);
      CHECK(r.config.json == load_config(file));
    }
  }
  // Overrides reach every run.
  for (const auto& r : load_grid(root + "thesis/grid.json", {"train.epochs=2"})) {
    CHECK(r.config.json["train"]["epochs"] == 2);
    CHECK(r.config.train.epochs == 2);
  }
}

TEST_CASE("config: grid files are validated", "[train][config]") {
  ScratchDir dir("train_config");
  dir.write("base.json", R"({"model": {"base": 4}})");
  std::string typo = dir.write("g1.json", R"({"base": "base.json", "topologies": ["late"],
                                               "inputz": [["rgb", "alt"]]})");
  CHECK(error_of([&] { load_grid(typo); }) ==
        typo + ": inputz: unknown grid key (did you mean inputs?)");
  std::string bad = dir.write("g2.json", R"({"base": "base.json", "topologies": ["lat"],
                                             "inputs": [["rgb", "alt"]]})");
  CHECK(error_of([&] { load_grid(bad); }).find("topologies[0]: model.topology: unknown value \"lat\"") !=
        std::string::npos);
  std::string runs = dir.write("g3.json", R"({"base": "base.json", "set": {"train": {"epochs": 3}},
      "runs": [{"name": "a", "set": {"data": {"inputs": ["alt"]}, "model": {"topology": "single"}}},
               {"name": "b", "set": {"model": {"topology": "cross", "skip_routing": [0, 0]},
                                     "data": {"inputs": ["rgb", "adi"]}}}]})");
  auto expanded = load_grid(runs);
  REQUIRE(expanded.size() == 2);
  CHECK(expanded[0].name == "a");
  CHECK(expanded[0].config.json["model"]["base"] == 4);
  CHECK(expanded[1].config.json["train"]["epochs"] == 3);
  CHECK(expanded[1].config.json["model"]["skip_routing"] == json::array({0, 0}));
  CHECK(expanded[1].config.model.skip_routing == std::vector<int>{0, 0});
  std::string dup = dir.write("g4.json", R"({"base": "base.json",
      "runs": [{"name": "a"}, {"name": "a"}]})");
  CHECK(error_of([&] { load_grid(dup); }) == dup + ": two runs are named \"a\"");
}

TEST_CASE("config: every config in configs/ loads and builds", "[train][config]") {
  int configs = 0, grids = 0;
  for (const auto& file : config_files(ROADFUSE_SOURCE_DIR "/configs")) {
    INFO(file);
    json doc = json::parse(roadfuse::nn::read_file(file));
    if (is_grid(doc)) {
      CHECK_FALSE(load_grid(file).empty());
      ++grids;
      continue;
    }
    RunConfig c;
    REQUIRE_NOTHROW(c = load_run_config(file));
    // Building allocates every weight: build the configured model only at small widths, and
    // at base 64 check the architecture through the summary of a base-4 twin.
    const int base = c.model.base;
    roadfuse::fusion::ModelOptions small = c.model;
    small.base = std::min(base, 4);
    FusionModel model(small);
    CHECK(model.input_channels() > 0);
    CHECK(model.modalities() == c.json["data"]["inputs"].get<std::vector<std::string>>());
    CHECK(summarize(model, c.data.height, c.data.width).total_params == model.parameter_count());
    if (base <= 16) {
      FusionModel full(c.model);
      CHECK(full.parameter_count() > 0);
    }
    ++configs;
  }
  CHECK(configs >= 31);  // base.json, 15 thesis rows, demo/base.json and 15 demo rows
  CHECK(grids == 2);
}

TEST_CASE("config: thesis configs carry the thesis hyper-parameters", "[train][config]") {
  json c = load_config(ROADFUSE_SOURCE_DIR "/configs/thesis/early_rgb_adi.json");
  CHECK(c["train"]["optimizer"] == "adam");
  CHECK(c["train"]["lr"].get<double>() == Approx(1e-4));
  CHECK(c["train"]["batch"] == 4);
  CHECK(c["train"]["epochs"] == 60);
  CHECK(c["data"]["height"] == 125);
  CHECK(c["data"]["width"] == 414);
  CHECK(c["data"]["folds"] == 5);
  CHECK(c["model"]["base"] == 64);
  CHECK(c["model"]["topology"] == "early");
  CHECK(c["data"]["inputs"] == json::array({"rgb", "adi"}));
  json d = load_config(ROADFUSE_SOURCE_DIR "/configs/demo/early_rgb_adi.json");
  CHECK(d["data"]["folds"] == 5);
  CHECK(d["data"]["root"] == "datasets/synth");
  CHECK(d["model"]["base"].get<int>() <= 16);
}

TEST_CASE("config: every key reaches its typed option", "[train][config]") {
  ScratchDir dir("train_config");
  const std::string path = dir.write("all.json", R"({
    "data": {"root": "somewhere", "inputs": ["adi", "rgb"], "height": 64, "width": 200,
             "cache_dir": "c2", "seed": 7, "test_frames": 11, "folds": 3, "val_fraction": 0.25,
             "max_frames": 40,
             "augment": {"mode": "online", "copies": 3, "mirror": false, "elastic_alpha": 5,
                         "elastic_sigma": 1.5, "brightness": 0.1, "contrast": 0.3},
             "lidar": {"adi_radius": 2, "alt_clip_percentile": 1.5, "resolution": "network",
                       "adi_scale": "log"}},
    "model": {"topology": "cross", "depth": 3, "base": 8, "batch_norm": true, "dropout": 0.25,
              "padding": "reflect", "skip_routing": [1, 0]},
    "train": {"epochs": 9, "batch": 2, "optimizer": "sgd", "lr": 0.02, "weight_decay": 0.001,
              "momentum": 0.8, "nesterov": true, "betas": [0.7, 0.95], "eps": 1e-6,
              "schedule": "poly", "step_size": 4, "gamma": 0.5, "power": 2.0, "loss": "bce_dice",
              "pos_weight": 1.5, "early_stopping": 5, "threads": 3, "seed": 11, "log_every": 2},
    "eval": {"bev": false, "pictures": 2}})");
  const RunConfig c = load_run_config(path);
  CHECK(c.data.root == "somewhere");
  CHECK(c.data.inputs == std::vector<std::string>{"adi", "rgb"});
  CHECK(c.data.height == 64);
  CHECK(c.data.width == 200);
  CHECK(c.data.cache_dir == "c2");
  CHECK(c.data.split.seed == 7);
  CHECK(c.data.split.test_frames == 11);
  CHECK(c.data.split.folds == 3);
  CHECK(c.data.split.val_fraction == 0.25);
  CHECK(c.data.split.max_frames == 40);
  CHECK(c.data.augment.mode == "online");
  CHECK(c.data.augment.copies == 3);
  CHECK_FALSE(c.data.augment.mirror);
  CHECK(c.data.augment.elastic_alpha == 5.0);
  CHECK(c.data.augment.elastic_sigma == 1.5);
  CHECK(c.data.augment.brightness == 0.1);
  CHECK(c.data.augment.contrast == 0.3);
  CHECK(c.data.lidar.adi_radius == 2);
  CHECK(c.data.lidar.alt_clip_percentile == 1.5);
  CHECK(c.data.lidar.resolution == "network");
  CHECK(c.data.lidar.adi_scale == "log");
  CHECK(c.model.topology == "cross");
  CHECK(c.model.inputs == c.data.inputs);
  CHECK(c.model.depth == 3);
  CHECK(c.model.base == 8);
  CHECK(c.model.batch_norm);
  CHECK(c.model.dropout == 0.25);
  CHECK(c.model.padding == roadfuse::nn::PadMode::Reflect);
  CHECK(c.model.skip_routing == std::vector<int>{1, 0});
  CHECK(c.model.seed == 11);
  CHECK(c.train.epochs == 9);
  CHECK(c.train.batch == 2);
  CHECK(c.train.optimizer.kind == "sgd");
  CHECK(c.train.optimizer.lr == 0.02);
  CHECK(c.train.optimizer.weight_decay == 0.001);
  CHECK(c.train.optimizer.momentum == 0.8);
  CHECK(c.train.optimizer.nesterov);
  CHECK(c.train.optimizer.beta1 == 0.7);
  CHECK(c.train.optimizer.beta2 == 0.95);
  CHECK(c.train.optimizer.eps == 1e-6);
  CHECK(c.train.schedule.kind == "poly");
  CHECK(c.train.schedule.step_size == 4);
  CHECK(c.train.schedule.gamma == 0.5);
  CHECK(c.train.schedule.power == 2.0);
  CHECK(c.train.loss.kind == "bce_dice");
  CHECK(c.train.loss.pos_weight == 1.5);
  CHECK(c.train.early_stopping == 5);
  CHECK(c.train.threads == 3);
  CHECK(c.train.seed == 11);
  CHECK(c.train.log_every == 2);
  CHECK_FALSE(c.eval.bev);
  CHECK(c.eval.pictures == 2);
  CHECK(c.json == load_config(path));
  CHECK(run_name(c) == "cross_adi_rgb");
  // The defaults of the schema are the option structs' defaults.
  const RunConfig d = run_config(json::object(), "empty");
  const RunConfig plain;
  CHECK(d.data.height == plain.data.height);
  CHECK(d.data.augment.copies == plain.data.augment.copies);
  CHECK(d.model.base == plain.model.base);
  CHECK(d.train.optimizer.lr == plain.train.optimizer.lr);
  CHECK(d.train.schedule.step_size == plain.train.schedule.step_size);
  CHECK(d.eval.pictures == plain.eval.pictures);
  json recorded = default_config();
  recorded["data"].erase("view");  // left out of the record at their defaults
  recorded["data"].erase("bev");
  CHECK(d.json == recorded);
}

TEST_CASE("config: the layers' options are checked where the JSON is read", "[train][config]") {
  ScratchDir dir("train_config");
  auto err = [&](const std::string& text) {
    std::string path = dir.write("c.json", text);
    std::string e = error_of([&] { load_run_config(path); });
    REQUIRE(e.rfind(path + ": ", 0) == 0);
    return e.substr(path.size() + 2);
  };
  CHECK(err(R"({"train": {"optimizer": "adagrad"}})").rfind("train.optimizer: unknown value \"adagrad\"", 0) == 0);
  CHECK(err(R"({"train": {"betas": [0.9]}})").rfind("train.betas: expected an array of 2 numbers", 0) == 0);
  CHECK(err(R"({"train": {"schedule": "exponential"}})").rfind("train.schedule: unknown value", 0) == 0);
  CHECK(err(R"({"train": {"step_size": 0}})").rfind("train.step_size: must be >= 1", 0) == 0);
  CHECK(err(R"({"train": {"step_size": 2.5}})") == "train.step_size: expected an integer, got number 2.5");
  CHECK(err(R"({"data": {"augment": {"mode": "sometimes"}}})").rfind("data.augment.mode: unknown value", 0) == 0);
  CHECK(err(R"({"data": {"lidar": {"resolution": "half"}}})").rfind("data.lidar.resolution: unknown value \"half\"", 0) == 0);
  CHECK(err(R"({"data": {"lidar": {"adi_scale": "sqrt"}}})").rfind("data.lidar.adi_scale: unknown value \"sqrt\"", 0) == 0);
  CHECK(err(R"({"train": {"precision": "fp16"}})").rfind("train.precision: unknown value \"fp16\"", 0) == 0);
  CHECK(err(R"({"train": {"conv_algorithm": "fft"}})").rfind("train.conv_algorithm: unknown value \"fft\"", 0) == 0);
  CHECK(err(R"({"train": {"conv_algorithm": 1}})").rfind("train.conv_algorithm: expected a string", 0) == 0);
  CHECK(err(R"({"data": {"augment": {"copies": "ten"}}})").rfind("data.augment.copies: expected an integer", 0) == 0);
  CHECK(err(R"({"data": {"augment": {"elastic_sigma": 0}}})").rfind("data.augment.elastic_sigma: must be > 0", 0) == 0);
  CHECK(err(R"({"data": {"inputs": ["rgb", "rgb"]}})").rfind("data.inputs[1]: \"rgb\" is listed twice", 0) == 0);
  CHECK(err(R"({"model": {"topology": "early"}, "data": {"inputs": ["adi"], "test_frames": 4, "max_frames": 8}})")
            .rfind("data.test_frames: 0 test frames of 8 (data.test_frames 4 scaled to 8 frames: "
                   "round(4 x 8 / 289) = 0)", 0) == 0);
}

TEST_CASE("config: data.test_frames and data.max_frames follow the one scaled rule of the splits",
          "[train][config]") {
  ScratchDir dir("train_config");
  auto load = [&](const std::string& json) { return load_run_config(dir.write("t.json", json)); };
  // prepare --help's own example: 89 test frames scaled to 20 frames are 6, 14 are left for 5 folds.
  CHECK_NOTHROW(load(R"({"data": {"test_frames": 89, "max_frames": 20}})"));
  // 12 frames: 13 scaled is 1 test frame, 11 left (before, no value passed both checks).
  CHECK_NOTHROW(load(R"({"data": {"test_frames": 13, "max_frames": 12}})"));
  CHECK_THROWS_WITH(load(R"({"data": {"test_frames": 12, "max_frames": 12}})"),
                    Catch::Contains("data.test_frames: 0 test frames of 12") &&
                        Catch::Contains("round(12 x 12 / 289) = 0") && Catch::Contains("at least 13") &&
                        Catch::Contains("data.max_frames = 12"));
  CHECK_THROWS_WITH(load(R"({"data": {"test_frames": 250, "max_frames": 8}})"),
                    Catch::Contains("data.test_frames: 7 test frames of 8") &&
                        Catch::Contains("leave 1 frames for training, fewer than 5"));
  // The splits apply the same count to the frames they get.
  std::vector<std::string> ids;
  for (int i = 0; i < 12; ++i) ids.push_back("um_0000" + std::to_string(10 + i));
  roadfuse::data::SplitOptions split;
  split.test_frames = 13;
  split.folds = 5;
  CHECK(roadfuse::data::make_splits(ids, split).test.size() == 1);
  CHECK(roadfuse::data::test_frame_count(split, 12) == 1);
}

TEST_CASE("config: a number written 6 or 6.0 gives the same cache", "[train][config]") {
  ScratchDir dir("train_config");
  const RunConfig a = load_run_config(dir.write("a.json", R"({"data": {"augment": {"elastic_alpha": 6}}})"));
  const RunConfig b = load_run_config(dir.write("b.json", R"({"data": {"augment": {"elastic_alpha": 6.0}}})"));
  const RunConfig c = load_run_config(dir.write("c.json", R"({"data": {"augment": {"elastic_alpha": 6.5}}})"));
  CHECK(roadfuse::data::cache_hash(a.data) == roadfuse::data::cache_hash(b.data));
  CHECK(roadfuse::data::cache_hash(a.data) != roadfuse::data::cache_hash(c.data));
}

TEST_CASE("config: integers that would wrap and non-finite numbers are refused", "[train][config]") {
  ScratchDir dir("train_config");
  auto err = [&](const std::string& text) {
    std::string path = dir.write("c.json", text);
    return error_of([&] { load_run_config(path); });
  };
  // 4294967298 would narrow to 2 epochs, 3e9 to a negative one.
  CHECK(err(R"({"train": {"epochs": 4294967298}})").find("train.epochs: must be <= 2147483647") !=
        std::string::npos);
  CHECK(err(R"({"train": {"epochs": 3000000000}})").find("train.epochs: must be <= 2147483647") !=
        std::string::npos);
  CHECK(err(R"({"data": {"seed": 9223372036854775807}})").find("data.seed: must be <=") != std::string::npos);
  CHECK(err(R"({"model": {"topology": "cross", "skip_routing": [4294967296, 0]},
                "data": {"inputs": ["rgb", "adi"]}})")
            .find("model.skip_routing[0]: out of range") != std::string::npos);
  CHECK(err(R"({"train": {"epochs": 2147483647}})").empty());
  json c = default_config();
  // (JSON cannot spell inf; an overflowing literal is refused one way or another.)
  CHECK(error_of([&] { apply_override(c, "train.lr=1e999"); }).find("train.lr: ") != std::string::npos);
}

TEST_CASE("config: train.conv_algorithm reaches the model", "[train][config][winograd]") {
  ScratchDir dir("train_config_conv_algorithm");
  CHECK(load_run_config(dir.write("plain.json", "{}")).model.conv_algorithm ==
        roadfuse::nn::ConvAlgorithm::direct);  // the default
  for (const std::string name : {"direct", "winograd", "auto"}) {
    std::string text = R"({"train": {"conv_algorithm": ")";
    text.append(name).append(R"("}})");
    const RunConfig c = load_run_config(dir.write(std::string(name).append(".json"), text));
    CHECK(c.train.conv_algorithm == name);
    CHECK(roadfuse::nn::conv_algorithm_name(c.model.conv_algorithm) == name);
    // What the run records: the default stays out, so a direct run records what it did before
    // the key existed.
    if (name == "direct")
      CHECK_FALSE(c.json["train"].contains("conv_algorithm"));
    else
      CHECK(c.json["train"]["conv_algorithm"] == name);
  }
}

TEST_CASE("config: train.precision reaches the model, and bf16 is refused where it cannot run",
          "[train][config][bf16]") {
  ScratchDir dir("train_config");
  const std::string path = dir.write("bf16.json", R"({"train": {"precision": "bf16"}})");
  CHECK(load_run_config(path, {"train.precision=fp32"}).model.precision ==
        roadfuse::nn::Precision::fp32);
  CHECK(load_run_config(dir.write("plain.json", "{}")).train.precision == "fp32");  // the default
  if (roadfuse::nn::bf16_supported()) {
    const RunConfig c = load_run_config(path);
    CHECK(c.train.precision == "bf16");
    CHECK(c.model.precision == roadfuse::nn::Precision::bf16);  // the model is built with it
  }
  setenv("ROADFUSE_DISABLE_BF16", "1", 1);
  // A config to run names its file, the key and why.
  CHECK_THROWS_WITH(load_run_config(path), Catch::StartsWith(path + ": train.precision: \"bf16\": ") &&
                                               Catch::Contains("ROADFUSE_DISABLE_BF16"));
  // A checkpoint's config stays readable (run_config); its model is refused when built.
  const RunConfig stored = run_config(nlohmann::json::parse(R"({"train": {"precision": "bf16"}})"),
                                      "a checkpoint");
  CHECK(stored.model.precision == roadfuse::nn::Precision::bf16);
  CHECK_THROWS_WITH(roadfuse::fusion::FusionModel(stored.model),
                    Catch::StartsWith("train.precision: \"bf16\": "));
  unsetenv("ROADFUSE_DISABLE_BF16");
}

TEST_CASE("config: a key given twice in one object is refused, naming the file and the key", "[train][config]") {
  ScratchDir dir("train_config");
  const std::string top = dir.write("top.json", R"({"train": {"lr": 0.01}, "train": {"epochs": 3}})");
  CHECK_THROWS_WITH(load_run_config(top), Catch::Contains(top) && Catch::Contains("key 'train'") &&
                                              Catch::Contains("twice"));
  const std::string nested = dir.write("nested.json", R"({"data": {"augment": {"copies": 2, "mirror": true, "copies": 4}}})");
  CHECK_THROWS_WITH(load_run_config(nested),
                    Catch::Contains(nested) && Catch::Contains("key 'data.augment.copies'") && Catch::Contains("twice"));
  // The same name in two objects is no duplicate; nor is a base's key set again by the child.
  const std::string fine = dir.write("fine.json", R"({"data": {"seed": 1}, "train": {"seed": 1}})");
  CHECK(load_run_config(fine).data.split.seed == 1);
  const std::string child = dir.write("child.json", R"({"base": "fine.json", "data": {"seed": 2}})");
  CHECK(load_run_config(child).data.split.seed == 2);
  // In a base file too.
  const std::string bad_base = dir.write("bad_base.json", R"({"model": {"base": 8, "base": 16}})");
  const std::string inherits = dir.write("inherits.json", R"({"base": "bad_base.json"})");
  CHECK_THROWS_WITH(load_run_config(inherits), Catch::Contains("bad_base.json") && Catch::Contains("key 'model.base'"));
}

TEST_CASE("config: a number out of double range names the file", "[train][config]") {
  ScratchDir dir("train_config");
  const std::string path = dir.write("huge.json", R"({"train": {"lr": 1e400}})");
  CHECK_THROWS_WITH(load_run_config(path), Catch::StartsWith(path + ": ") && Catch::Contains("1e400"));
}
