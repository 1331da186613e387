#pragma once
// The trainer's checkpoints: the model (and optimizer) through nn/checkpoint.h, plus the
// trainer's own position and bookkeeping in the metadata, so --resume continues exactly.
#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>

#include "fusion/model.h"
#include "nn/optim.h"

namespace roadfuse::train {

struct RunState {
  int epoch = 0;              // epochs completed
  int64_t step_in_epoch = 0;  // batches done in the current epoch (an interrupted epoch)
  int64_t step = 0;           // optimizer steps in all
  double best_val_maxf = -1;
  int best_epoch = -1;
  int stale_epochs = 0;       // epochs since the best validation MaxF (early stopping)
  bool finished = false;
  int fold = -1;              // the cross-validation fold trained, -1 for the plain split
};

// Writes `path` (and, with an optimizer, its .optim.safetensors companion) atomically.
void save_run_checkpoint(const std::string& path, const fusion::FusionModel& model,
                         const nn::Optimizer* optimizer, const nlohmann::json& config,
                         const RunState& state);

// Restores the model (and optimizer) from `path`. Throws, naming the file, when the
// checkpoint's architecture differs from `config`'s model.
RunState load_run_checkpoint(const std::string& path, fusion::FusionModel& model,
                             nn::Optimizer* optimizer, const nlohmann::json& config);

// The resolved config stored in a checkpoint's metadata (for eval/predict).
nlohmann::json checkpoint_config(const std::string& path);

}  // namespace roadfuse::train
