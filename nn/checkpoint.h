#pragma once
// Checkpoints: a model file and an optimizer file, both safetensors, side by side in a run folder.
//
//   <dir>/<name>.safetensors        the model's state_dict (parameters and buffers, PyTorch names);
//                                   __metadata__: "format" = "roadfuse-1", "config" (the resolved
//                                   config as JSON), "epoch", "step", plus the caller's extras
//   <dir>/<name>.optim.safetensors  the optimizer state (see nn/optim.h for the names);
//                                   __metadata__: "format", "epoch", "step", "optimizer" (kind),
//                                   "hyperparameters" (JSON), "lr", "optimizer_steps", the extras;
//                                   the model file then also has "optimizer_file" (its file name)
//
// A trainer keeps e.g. "last" (every epoch, for resuming) and "best" (for evaluation) in its run
// folder. Bit-exact resume also needs the trainer's RNG state: pass it in `extra` and read it
// back from CheckpointInfo::metadata.
//
// The pair as one unit: each file is written atomically, the optimizer file first, and the model
// file records the optimizer file's name ("optimizer_file" in its metadata). A save that must
// survive a kill at any moment writes the optimizer file under a new, step-tagged name
// (checkpoint_paths_at_step: <name>.optim.step<N>.safetensors), so the previous pair stays whole
// until the model file's rename commits the new one; load_committed_checkpoint follows the model
// file to its optimizer file, and remove_uncommitted_optimizer_files clears the older ones.
// Halves of two different saves (epoch/step disagree) are refused rather than resumed.
//
// No NaN or infinite value is written or loaded: save_checkpoint and load_checkpoint refuse
// them, naming the file and the tensor; so are values no training run makes (a negative
// batch-norm running_var or Adam exp_avg_sq, a negative or fractional num_batches_tracked).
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
// The same model file with a step-tagged optimizer file: <dir>/<name>.optim.step<step>.safetensors.
CheckpointPaths checkpoint_paths_at_step(const std::string& model_path, int64_t step);
// The pair a model file commits: the optimizer file named in its metadata, or (for a model file
// saved without one, or before the name was recorded) checkpoint_paths_for's companion.
CheckpointPaths committed_checkpoint_paths(const std::string& model_path);
// Removes the optimizer files of <dir>/<name> (<name>.optim.safetensors and
// <name>.optim.step<N>.safetensors) other than `committed.optimizer`.
void remove_uncommitted_optimizer_files(const CheckpointPaths& committed);

struct CheckpointInfo {
  nlohmann::json config;  // the resolved config the model was trained with
  int epoch = 0;
  int64_t step = 0;
  std::map<std::string, std::string> metadata;            // all of the model file's metadata
  std::map<std::string, std::string> optimizer_metadata;  // the optimizer file's, if loaded
};

// Writes the optimizer file (unless `optimizer` is null), then the model file, which names it.
// `extra` keys must not be one of the reserved keys above (std::invalid_argument). A NaN or
// infinite value in the model or the optimizer state is refused before anything is written
// (std::runtime_error naming the file and the tensor). Errors name the path.
void save_checkpoint(const CheckpointPaths& paths, const Module& model, const Optimizer* optimizer,
                     const nlohmann::json& resolved_config, int epoch, int64_t step,
                     const std::map<std::string, std::string>& extra = {});

// Restores the model strictly (missing, unexpected or mis-shaped tensors are errors naming them)
// and, when `optimizer` is given, its state, step count and learning rate from the optimizer
// file, which must come from the same save (same epoch and step) and the same optimizer kind.
// A model file that names another optimizer file than `paths.optimizer`, and a NaN or infinite
// value in either file, are errors naming the file (and the tensor).
// Everything is validated before anything is changed: on error nothing has been loaded.
CheckpointInfo load_checkpoint(const CheckpointPaths& paths, Module& model,
                               Optimizer* optimizer = nullptr);
// load_checkpoint of committed_checkpoint_paths(model_path), reading the model file once.
CheckpointInfo load_committed_checkpoint(const std::string& model_path, Module& model,
                                         Optimizer* optimizer = nullptr);

// The model file's config, epoch, step and metadata, without a model (e.g. to build the model
// from the stored config before loading it).
CheckpointInfo read_checkpoint_info(const std::string& model_path);

}  // namespace roadfuse::nn
