#pragma once
// The models a command runs (eval, predict, ensemble, robustness, export): named checkpoints,
// found in one way, loaded in one way.
//
// A run folder (--run DIR) means the same to every command:
// - a train run (DIR/best.safetensors): its best checkpoint;
// - a cv run (DIR/fold_<k>/): every fold of its data config (data.folds, read from
//   DIR/config.resolved.json), each finished (fold_<k>/metrics.json beside best.safetensors);
// - an ablate run (DIR/<model>/, each a cv or a train run): every model's folds as above.
// `fold` >= 0 picks that fold of a cv run (of every model of an ablate run). A missing or
// unfinished fold is an error naming it unless `allow_partial`, which leaves it out with a
// warning naming it.
#include <memory>
#include <string>
#include <vector>

#include "fusion/model.h"
#include "train/core/checkpoint_io.h"
#include "train/core/config.h"

namespace roadfuse::train {

// One model: a checkpoint and its row label in a report.
struct ModelSpec {
  std::string name;
  std::string checkpoint;  // .safetensors
};

// What the shared command-line options name (train/cli/options.h): checkpoints, or a run folder.
struct ModelSelection {
  std::vector<std::string> checkpoints;
  std::string run;
  int fold = -1;                       // with run: -1 every fold, else that one
  bool allow_partial = false;          // with run: leave out missing or unfinished folds
  std::vector<std::string> overrides;  // --set on every stored config (e.g. data.root=DIR)
};

// Names checkpoints by their folders (".../early_rgb_adi/fold_0/best.safetensors" and
// ".../early_rgb_adi/best.safetensors" -> "early_rgb_adi"); the path itself where two would
// share a name. Models of a run are named "fold_<k>" (cv), "<model>/fold_<k>" (ablate) or
// "<model>" (ablate with a fold, train run). The same checkpoint given twice is an error naming it.
std::vector<ModelSpec> models_of_checkpoints(const std::vector<std::string>& checkpoints);

// The models of a run folder, as the header says, in fold order (models sorted by name).
// Throws naming the folder when it is none of the three kinds, and the fold when one is missing
// or unfinished (unless allow_partial), or when `fold` is not one of the run's folds.
std::vector<ModelSpec> models_of_run(const std::string& run_dir, int fold, bool allow_partial);

// Either checkpoints or a run (exactly one); `command` names the caller in errors.
std::vector<ModelSpec> select_models(const ModelSelection& selection, const std::string& command);

// A checkpoint ready to apply: its stored config with `overrides` applied, the model built from
// that config with its weights (in eval mode), and the trainer's state (best_val_maxf, fold...).
struct LoadedModel {
  ModelSpec spec;
  RunConfig run;
  std::unique_ptr<fusion::FusionModel> model;
  RunState state;
};
LoadedModel load_model(const ModelSpec& spec, const std::vector<std::string>& overrides = {});

}  // namespace roadfuse::train
