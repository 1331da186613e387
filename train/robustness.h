#pragma once
// The corruption benchmark behind `roadfuse robustness` (docs/ROBUSTNESS.md).
//
// For each model (a checkpoint with its stored config) the clean row is scored exactly as
// `roadfuse eval` scores the test split (the cached test samples, train/evaluate.h). Each
// corruption x severity then reads the test frames again from the dataset, corrupts their raw
// inputs (data/corruptions.h), runs the normal pipeline (LiDAR images, resize, normalise; the
// network input of data::network_input, i.e. what the cache would store) and scores with the
// same devkit metrics, perspective and (when the calib allows it) bird's-eye view. A corruption
// that changes no input of a model is "n/a" for it. Every frame is corrupted once per
// (corruption, severity) with a seed from (seed, name, severity, frame id), so every model sees
// the same corrupted frames.
#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace roadfuse::train {

struct RobustnessOptions {
  std::vector<std::string> corruptions;  // names of data/corruptions.h
  std::vector<int> severities = {1, 2, 3, 4, 5};
  uint64_t seed = 0;
  bool bev = true;                       // also score in bird's-eye view where the calib allows
  std::vector<std::string> overrides;    // --set on every stored config (e.g. data.root=DIR)
  bool contact_sheet = true;             // contact_sheet.png of the first test frame
};

struct RobustnessModel {
  std::string name;        // row label
  std::string checkpoint;  // .safetensors
};

// The models of a run folder: its best.safetensors (a train run) or, for a cv run, fold_<fold>'s,
// or for an ablate run every <model>/fold_<fold>/best.safetensors (or <model>/best.safetensors,
// as `train --fold K --out <run>/<model>` leaves it), named by their folders.
// Throws naming the folder when it holds none.
std::vector<RobustnessModel> models_of_run(const std::string& run_dir, int fold);
// Names checkpoints by their folders (".../early_rgb_adi/fold_0/best.safetensors" ->
// "early_rgb_adi"); the path itself where two would share a name.
std::vector<RobustnessModel> models_of_checkpoints(const std::vector<std::string>& checkpoints);

// Scores every model clean and under every corruption x severity and writes
// out_dir/robustness.{md,csv,json} (atomically), heatmap.png and contact_sheet.png. Returns the json.
nlohmann::json run_robustness(const std::vector<RobustnessModel>& models,
                              const RobustnessOptions& options, const std::string& out_dir);

// The report's markdown and csv from its json (used by run_robustness; tests read them).
std::string robustness_markdown(const nlohmann::json& report);
std::string robustness_csv(const nlohmann::json& report);

}  // namespace roadfuse::train
