// The models a command runs (train/apply/models.h): what --run means for a train, cv and ablate
// folder, --fold, missing and unfinished folds with and without --allow-partial, naming, and the
// same checkpoint given twice. The folders are laid out by hand: discovery reads no checkpoint.
#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include "tests/test_helpers.h"
#include "train/apply/models.h"

namespace fs = std::filesystem;
using namespace roadfuse;

namespace {

using Folder = test::ScratchDir;

void touch(const fs::path& file, const std::string& text = "{}") {
  fs::create_directories(file.parent_path());
  std::ofstream(file) << text;
}

// A finished fold (or train run): best.safetensors and metrics.json.
void finished(const fs::path& dir) {
  touch(dir / "best.safetensors", "");
  touch(dir / "metrics.json");
}

void cv_run(const fs::path& dir, int folds) {
  touch(dir / "config.resolved.json", R"({"data": {"folds": )" + std::to_string(folds) + "}}");
  for (int k = 0; k < folds; ++k) finished(dir / ("fold_" + std::to_string(k)));
}

std::vector<std::string> names(const std::vector<train::ModelSpec>& models) {
  std::vector<std::string> out;
  for (const auto& m : models) out.push_back(m.name);
  return out;
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("train: --run of a cv folder is every fold, --fold K one of them", "[train][models]") {
  Folder run("roadfuse_models_cv");
  cv_run(run.path, 3);
  const auto all = train::models_of_run(run.path.string(), -1, false);
  CHECK(names(all) == std::vector<std::string>{"fold_0", "fold_1", "fold_2"});
  CHECK(all[1].checkpoint == (run.path / "fold_1" / "best.safetensors").string());
  const auto one = train::models_of_run(run.path.string(), 2, false);
  REQUIRE(one.size() == 1);
  CHECK(one[0].checkpoint == (run.path / "fold_2" / "best.safetensors").string());
  // A fold the run does not have is refused, naming the range (5, or -1 through the CLI check).
  CHECK_THAT(error_of([&] { train::models_of_run(run.path.string(), 5, false); }),
             Catch::Contains("--fold 5") && Catch::Contains("folds 0..2"));
}

TEST_CASE("train: a missing or unfinished fold is refused by name, or left out with --allow-partial",
          "[train][models]") {
  Folder run("roadfuse_models_partial");
  cv_run(run.path, 4);
  fs::remove(run.path / "fold_1" / "best.safetensors");  // deleted
  fs::remove(run.path / "fold_2" / "metrics.json");      // killed mid-training: a best, no scores
  fs::remove_all(run.path / "fold_3");                   // never started
  const std::string error = error_of([&] { train::models_of_run(run.path.string(), -1, false); });
  CHECK_THAT(error, Catch::Contains("3 model(s) missing or unfinished") && Catch::Contains("fold_1") &&
                        Catch::Contains("fold_2 (unfinished") && Catch::Contains("fold_3 (missing") &&
                        Catch::Contains("--allow-partial"));
  CHECK(names(train::models_of_run(run.path.string(), -1, true)) == std::vector<std::string>{"fold_0"});
  // --fold of a finished fold needs no --allow-partial; of an unfinished one it is refused.
  CHECK(train::models_of_run(run.path.string(), 0, false).size() == 1);
  CHECK_THAT(error_of([&] { train::models_of_run(run.path.string(), 2, false); }), Catch::Contains("fold_2"));
  // Nothing finished at all is an error even with --allow-partial.
  fs::remove(run.path / "fold_0" / "metrics.json");
  CHECK_THAT(error_of([&] { train::models_of_run(run.path.string(), -1, true); }),
             Catch::Contains("no finished model"));
}

TEST_CASE("train: --run of an ablate folder is every model's folds; of a train run its best", "[train][models]") {
  Folder run("roadfuse_models_ablate");
  cv_run(run.path / "early_rgb_adi", 2);
  cv_run(run.path / "cross_rgb_adi", 2);
  finished(run.path / "single_adi");  // `train --fold K --out <run>/<model>`
  fs::create_directories(run.path / "notes");  // neither kind: not a model
  CHECK(names(train::models_of_run(run.path.string(), -1, false)) ==
        std::vector<std::string>{"cross_rgb_adi/fold_0", "cross_rgb_adi/fold_1", "early_rgb_adi/fold_0",
                                 "early_rgb_adi/fold_1", "single_adi"});
  CHECK(names(train::models_of_run(run.path.string(), 1, false)) ==
        std::vector<std::string>{"cross_rgb_adi", "early_rgb_adi", "single_adi"});

  Folder single("roadfuse_models_train");
  finished(single.path);
  const auto best = train::models_of_run(single.path.string(), -1, false);
  REQUIRE(best.size() == 1);
  CHECK(best[0].checkpoint == (single.path / "best.safetensors").string());
  CHECK_THAT(error_of([&] { train::models_of_run(single.path.string(), 0, false); }),
             Catch::Contains("a train run has no folds"));
  fs::remove(single.path / "metrics.json");
  CHECK_THAT(error_of([&] { train::models_of_run(single.path.string(), -1, false); }),
             Catch::Contains("unfinished") && Catch::Contains("train --resume"));

  Folder empty("roadfuse_models_empty");
  CHECK_THAT(error_of([&] { train::models_of_run(empty.path.string(), -1, false); }),
             Catch::Contains("neither a train run"));
  CHECK_THAT(error_of([&] { train::models_of_run((empty.path / "absent").string(), -1, false); }),
             Catch::Contains("no such run folder"));
}

TEST_CASE("train: checkpoints are named by their folders, and one given twice is refused", "[train][models]") {
  Folder run("roadfuse_models_named");
  cv_run(run.path / "early", 2);
  finished(run.path / "cross");
  const std::string a = (run.path / "early" / "fold_0" / "best.safetensors").string();
  const std::string b = (run.path / "cross" / "best.safetensors").string();
  const std::string c = (run.path / "early" / "fold_1" / "best.safetensors").string();
  CHECK(names(train::models_of_checkpoints({a, b})) == std::vector<std::string>{"early", "cross"});
  // Two folds of one model would share a name: each is named by its path.
  CHECK(names(train::models_of_checkpoints({a, c})) == std::vector<std::string>{a, c});
  const std::string again = (run.path / "early" / "fold_0" / ".." / "fold_0" / "best.safetensors").string();
  CHECK_THAT(error_of([&] { train::models_of_checkpoints({a, b, again}); }), Catch::Contains("given twice"));

  train::ModelSelection selection;
  CHECK_THAT(error_of([&] { train::select_models(selection, "ensemble"); }),
             Catch::Contains("ensemble: give either checkpoints or --run"));
  selection.checkpoints = {a};
  selection.run = run.path.string();
  CHECK_THAT(error_of([&] { train::select_models(selection, "predict"); }), Catch::Contains("one of them"));
  selection.run.clear();
  selection.fold = 1;
  CHECK_THAT(error_of([&] { train::select_models(selection, "predict"); }), Catch::Contains("--fold goes with --run"));
}
