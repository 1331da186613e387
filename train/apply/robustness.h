#pragma once
// The corruption benchmark behind `roadfuse robustness` (docs/ROBUSTNESS.md).
//
// For each model (a checkpoint with its stored config) the clean row is scored exactly as
// `roadfuse eval` scores the test split (the cached test samples, train/apply/evaluate.h). Each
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

#include "train/apply/models.h"

namespace roadfuse::train {

struct RobustnessOptions {
  std::vector<std::string> corruptions;  // names of data/corruptions.h
  std::vector<int> severities = {1, 2, 3, 4, 5};
  uint64_t seed = 0;
  bool bev = true;                       // also score in bird's-eye view where the calib allows
  std::vector<std::string> overrides;    // --set on every stored config (e.g. data.root=DIR)
  bool contact_sheet = true;             // contact_sheet.png of the first test frame
  bool force = false;                    // write into an output folder that robustness did not make
};

// Scores every model clean and under every corruption x severity and writes
// out_dir/robustness.{md,csv,json} (atomically), heatmap.png and contact_sheet.png. Returns the json.
nlohmann::json run_robustness(const std::vector<ModelSpec>& models,
                              const RobustnessOptions& options, const std::string& out_dir);

}  // namespace roadfuse::train
