#pragma once
// The trainer's checkpoints: the model (and optimizer) through nn/checkpoint.h, plus the
// trainer's own position and bookkeeping in the metadata, so --resume continues exactly.
#include <nlohmann/json.hpp>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "fusion/model.h"
#include "nn/optim.h"
#include "train/core/config.h"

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

// Writes `path` (and, with an optimizer, its companion <name>.optim.step<N>.safetensors, N =
// state.step) so that a kill at any moment leaves the previous or the new pair whole: the model
// file, written last, names its optimizer file; older optimizer files are then removed.
// NaN or infinite values are refused (nothing written, the error names the tensor).
// `provenance` (eval/provenance.h), when not null, goes into the metadata as "provenance" (JSON).
void save_run_checkpoint(const std::string& path, const fusion::FusionModel& model,
                         const nn::Optimizer* optimizer, const nlohmann::json& config,
                         const RunState& state, const nlohmann::json& provenance = nullptr);

// Restores the model (and the optimizer, from the file `path` names) from `path`. Throws,
// naming the file, when the checkpoint's architecture differs from `config`'s model, or when
// it holds a NaN or infinite value (naming the tensor too).
RunState load_run_checkpoint(const std::string& path, fusion::FusionModel& model,
                             nn::Optimizer* optimizer, const nlohmann::json& config);

// The first key where two resolved configs' architectures differ (model section but for
// model.sync_bn, then data.inputs), as first_difference says it ("model.base: 4 there, 8 now",
// `stored` there); "" when they agree.
std::string architecture_difference(const nlohmann::json& stored, const nlohmann::json& config);
// Throws, naming `path` (the checkpoint `stored` comes from) and the first differing key, when
// the architectures differ.
void check_same_architecture(const nlohmann::json& stored, const nlohmann::json& config, const std::string& path);

// The trainer's state stored in a checkpoint (epoch, best epoch and MaxF, fold...), without its weights.
RunState checkpoint_state(const std::string& path);

// The resolved config stored in a checkpoint's metadata (train/apply/models.h loads models with it).
nlohmann::json checkpoint_config(const std::string& path);

// A model's inputs as a table cell: "rgb+adi".
std::string inputs_text(const std::vector<std::string>& inputs);

}  // namespace roadfuse::train
