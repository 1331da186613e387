// The models a command runs (train/apply/models.h).
#include "train/apply/models.h"

#include "train/core/conv_algorithms.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <set>
#include <stdexcept>

namespace roadfuse::train {
namespace fs = std::filesystem;
namespace {

// "fold_3" -> 3; -1 for any other name.
int fold_number(const std::string& name) {
  if (name.rfind("fold_", 0) != 0) return -1;
  const std::string digits = name.substr(5);
  if (digits.empty() || digits.size() > 6 || digits.find_first_not_of("0123456789") != std::string::npos) return -1;
  return std::stoi(digits);
}

std::vector<int> fold_folders(const fs::path& dir) {
  std::vector<int> folds;
  for (const auto& entry : fs::directory_iterator(dir))
    if (entry.is_directory() && fold_number(entry.path().filename().string()) >= 0)
      folds.push_back(fold_number(entry.path().filename().string()));
  std::sort(folds.begin(), folds.end());
  return folds;
}

// data.folds of a cv folder's resolved config; -1 when it has none to read.
int configured_folds(const fs::path& dir) {
  const fs::path resolved = dir / "config.resolved.json";
  if (!fs::is_regular_file(resolved)) return -1;
  std::ifstream in(resolved);
  try {
    const nlohmann::json j = nlohmann::json::parse(in);
    return j.at("data").at("folds").get<int>();
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(resolved.string() + ": cannot read data.folds (" + e.what() + ")");
  }
}

bool is_cv_run(const fs::path& dir) {
  return fs::is_regular_file(dir / "config.resolved.json") || !fold_folders(dir).empty();
}

struct Found {
  std::vector<ModelSpec> models;
  std::vector<std::string> left_out;  // "fold_1 (no best.safetensors)"
};

// A train run folder (or a fold's): its best checkpoint, finished. `resume` says how to finish it.
void add_train_run(const fs::path& dir, const std::string& name, const std::string& resume, Found& found) {
  const fs::path best = dir / "best.safetensors";
  if (!fs::exists(best)) found.left_out.push_back(dir.string() + " (no best.safetensors; " + resume + ")");
  else if (!fs::exists(dir / "metrics.json"))
    found.left_out.push_back(dir.string() + " (unfinished: no metrics.json; " + resume + ")");
  else found.models.push_back({name, best.string()});
}

// A cv run folder: its folds (or `fold`), each finished.
void add_cv_run(const fs::path& dir, const std::string& prefix, int fold, Found& found) {
  int folds = configured_folds(dir);
  const std::vector<int> present = fold_folders(dir);
  if (folds < 0) folds = present.empty() ? 0 : present.back() + 1;
  if (fold >= 0 && fold >= folds)
    throw std::runtime_error(dir.string() + ": --fold " + std::to_string(fold) + ": the run has folds 0.." +
                             std::to_string(folds - 1));
  for (int k = 0; k < folds; ++k) {
    if (fold >= 0 && k != fold) continue;
    const std::string fold_name = "fold_" + std::to_string(k);
    const fs::path fold_dir = dir / fold_name;
    const std::string name = prefix.empty() ? fold_name : fold >= 0 ? prefix : prefix + "/" + fold_name;
    if (!fs::is_directory(fold_dir)) found.left_out.push_back(fold_dir.string() + " (missing; run the cv again to train it)");
    else add_train_run(fold_dir, name, "run the cv again to finish it", found);
  }
}

}  // namespace

std::vector<ModelSpec> models_of_checkpoints(const std::vector<std::string>& checkpoints) {
  std::map<std::string, std::string> seen;  // normalised path -> as given
  for (const std::string& c : checkpoints) {
    const std::string key = fs::weakly_canonical(fs::absolute(c)).string();
    if (!seen.emplace(key, c).second)
      throw std::runtime_error(c + ": given twice (as " + seen.at(key) + " too); each model once");
  }
  // Named by the folder that says what the model is: a fold folder by its parent's name, a bare
  // file name (a checkpoint in the working folder) by itself.
  auto folder_name = [](const std::string& c) {
    const fs::path checkpoint(c);
    if (!checkpoint.has_parent_path()) return checkpoint.stem().string();
    fs::path dir = checkpoint.parent_path();
    if (fold_number(dir.filename().string()) >= 0 && dir.has_parent_path()) dir = dir.parent_path();
    const std::string name = fs::absolute(dir).lexically_normal().filename().string();
    return name.empty() ? c : name;
  };
  std::map<std::string, int> count;
  for (const std::string& c : checkpoints) ++count[folder_name(c)];
  std::vector<ModelSpec> models;
  for (const std::string& c : checkpoints) {
    const std::string name = folder_name(c);
    models.push_back({count[name] > 1 ? c : name, c});
  }
  return models;
}

std::vector<ModelSpec> models_of_run(const std::string& run_dir, int fold, bool allow_partial) {
  const fs::path dir(run_dir);
  if (!fs::is_directory(dir)) throw std::runtime_error(run_dir + ": --run: no such run folder");
  Found found;
  if (fs::exists(dir / "best.safetensors")) {
    if (fold >= 0)
      throw std::runtime_error(run_dir + ": --fold " + std::to_string(fold) + ": a train run has no folds");
    add_train_run(dir, dir.filename().string(), "continue it with train --resume", found);
  } else if (is_cv_run(dir)) {
    add_cv_run(dir, "", fold, found);
  } else {
    std::vector<fs::path> model_dirs;
    for (const auto& entry : fs::directory_iterator(dir))
      if (entry.is_directory() && (fs::exists(entry.path() / "best.safetensors") || is_cv_run(entry.path())))
        model_dirs.push_back(entry.path());
    std::sort(model_dirs.begin(), model_dirs.end());
    if (model_dirs.empty())
      throw std::runtime_error(run_dir + ": --run: neither a train run (best.safetensors), a cv run "
                               "(config.resolved.json, fold_<k>/) nor an ablate run (<model>/ holding either)");
    for (const fs::path& m : model_dirs) {
      const std::string name = m.filename().string();
      if (fs::exists(m / "best.safetensors"))  // train --fold K --out <run>/<model>
        add_train_run(m, name, "continue it with train --resume", found);
      else add_cv_run(m, name, fold, found);
    }
  }
  if (!found.left_out.empty()) {
    std::string list;
    for (const std::string& s : found.left_out) list += "\n  " + s;
    if (!allow_partial)
      throw std::runtime_error(run_dir + ": --run: " + std::to_string(found.left_out.size()) +
                               " model(s) missing or unfinished:" + list +
                               "\n(--allow-partial goes on without them)");
    std::cerr << "warning: " << run_dir << ": --allow-partial: leaving out" << list << "\n";
  }
  if (found.models.empty()) throw std::runtime_error(run_dir + ": --run: no finished model to run");
  return found.models;
}

std::vector<ModelSpec> select_models(const ModelSelection& selection, const std::string& command) {
  if (selection.checkpoints.empty() == selection.run.empty())
    throw std::runtime_error(command + ": give either checkpoints or --run (one of them)");
  if (selection.run.empty()) {
    if (selection.fold >= 0) throw std::runtime_error(command + ": --fold goes with --run");
    if (selection.allow_partial) throw std::runtime_error(command + ": --allow-partial goes with --run");
    return models_of_checkpoints(selection.checkpoints);
  }
  return models_of_run(selection.run, selection.fold, selection.allow_partial);
}

LoadedModel load_model(const ModelSpec& spec, const std::vector<std::string>& overrides) {
  LoadedModel m;
  m.spec = spec;
  nlohmann::json config = checkpoint_config(spec.checkpoint);
  for (const auto& o : overrides) apply_override(config, o);
  m.run = run_config(config, spec.checkpoint + " (stored config)");
  m.model = std::make_unique<fusion::FusionModel>(m.run.model);
  // train.conv_algorithm auto: the choices recorded beside the checkpoint by its training.
  load_conv_algorithms(m.run.model, fs::path(spec.checkpoint).parent_path().string());
  m.state = load_run_checkpoint(spec.checkpoint, *m.model, nullptr, m.run.json);
  m.model->eval();
  return m;
}

}  // namespace roadfuse::train
