#pragma once
// `roadfuse ensemble`: several checkpoints (the folds of a cv run, or models of different
// topologies and inputs) scored on the test frames one by one and as one merged confidence map
// (eval/ensemble.h has the merging methods).
//
// Each member is scored exactly as `roadfuse eval` scores it (its own cached test samples, its
// own preprocessing, the devkit metrics on its full-resolution 8-bit map), so the member rows
// are its eval numbers. The members' maps are then merged per frame at full resolution; with
// bev, also after the BEV transform (each member's map is transformed, then merged: the same
// for the pointwise methods, not for confidence's box filter). vote and confidence read each
// member's MaxF threshold on the frames being scored (perspective, or BEV for the BEV merge):
// the operating point the devkit's MaxF itself takes. The frames are those in every member's
// test split (all of them for the folds of one cv run), or with split "val" in every member's
// validation split (the originals, not the augmented copies; of a cv run's folds, none: each
// validates on other frames), read from the first member's data.root, which every member must
// share. A member trained with --fold K validates on fold K's frames.
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

#include "eval/ensemble.h"
#include "train/apply/models.h"

namespace roadfuse::train {

struct EnsembleOptions {
  eval::MergeOptions merge;            // weights empty: each member's validation MaxF
  bool bev = false;                    // also merge and score in bird's-eye view, write bev/ maps
  bool write_maps = true;              // the merged probability PNGs (devkit names)
  std::vector<std::string> overrides;  // --set on every stored config (e.g. data.root=DIR)
  std::string split = "test";          // or "val": the originals of each member's validation split
};

// The weights of `weighted` when none are given: each model's validation MaxF (best_val_maxf of
// its checkpoint, in order). Throws naming the checkpoint that holds none.
std::vector<double> validation_weights(const std::vector<const LoadedModel*>& models);

// Scores and merges; writes out_dir/ensemble.{md,csv,json} (atomically) and, with write_maps,
// out_dir/<devkit name>.png per frame (and out_dir/bev/ with bev). Returns the json.
nlohmann::json run_ensemble(const std::vector<ModelSpec>& members, const EnsembleOptions& options,
                            const std::string& out_dir);

}  // namespace roadfuse::train
