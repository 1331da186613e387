#pragma once
// Checkpoints: a model file and an optimizer file, both safetensors, side by side in a run folder.
//
//   <dir>/<name>.safetensors        the model's state_dict (parameters and buffers, PyTorch names);
//                                   __metadata__: "format" = "roadfuse-1", "config" (the resolved
//                                   config as JSON), "epoch", "step", plus the caller's extras
//   <dir>/<name>.optim.safetensors  the optimizer state (see nn/optim.h for the names);
//                                   __metadata__: "format", "epoch", "step", "optimizer" (kind),
//                                   "hyperparameters" (JSON), "lr", "optimizer_steps", the extras
//
// A trainer keeps e.g. "last" (every epoch, for resuming) and "best" (for evaluation) in its run
// folder. Each file is written atomically; the optimizer file first, so a crash between the two
// writes leaves a pair whose epoch/step disagree, which load_checkpoint refuses rather than
// resuming from mismatched halves. Bit-exact resume also needs the trainer's RNG state: pass it
// in `extra` and read it back from CheckpointInfo::metadata.
#include <cstdint>
#include <map>
#include <string>

#include <nlohmann/json.hpp>

#include "nn/module.h"
#include "nn/optim.h"

namespace roadfuse::nn {

inline constexpr char kCheckpointFormat[] = "roadfuse-1";

struct CheckpointPaths {
  std::string model;      // <dir>/<name>.safetensors
  std::string optimizer;  // <dir>/<name>.optim.safetensors
};
CheckpointPaths checkpoint_paths(const std::string& dir, const std::string& name);
// From a model file path ("runs/a/best.safetensors"); a path without the ".safetensors"
// extension gets it appended.
CheckpointPaths checkpoint_paths_for(const std::string& model_path);

struct CheckpointInfo {
  nlohmann::json config;  // the resolved config the model was trained with
  int epoch = 0;
  int64_t step = 0;
  std::map<std::string, std::string> metadata;            // all of the model file's metadata
  std::map<std::string, std::string> optimizer_metadata;  // the optimizer file's, if loaded
};

// Writes the optimizer file (unless `optimizer` is null), then the model file. `extra` keys must
// not be one of the reserved keys above (std::invalid_argument). Errors name the path.
void save_checkpoint(const CheckpointPaths& paths, const Module& model, const Optimizer* optimizer,
                     const nlohmann::json& resolved_config, int epoch, int64_t step,
                     const std::map<std::string, std::string>& extra = {});

// Restores the model strictly (missing, unexpected or mis-shaped tensors are errors naming them)
// and, when `optimizer` is given, its state, step count and learning rate from the optimizer
// file, which must come from the same save (same epoch and step) and the same optimizer kind.
// Everything is validated before anything is changed: on error nothing has been loaded.
CheckpointInfo load_checkpoint(const CheckpointPaths& paths, Module& model,
                               Optimizer* optimizer = nullptr);

// The model file's config, epoch, step and metadata, without a model (e.g. to build the model
// from the stored config before loading it).
CheckpointInfo read_checkpoint_info(const std::string& model_path);

}  // namespace roadfuse::nn
