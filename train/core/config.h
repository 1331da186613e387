#pragma once
// Run configs: JSON files with sections data, model, train, eval (schema: docs/CONFIG.md).
//
// The one place that reads config JSON. load_run_config resolves a file: "base" inheritance
// (paths relative to the file, deep merge, cycles rejected), then `--set a.b=v` overrides, then
// validation against the schema, then every default filled in, then the rules between keys; the
// result is a RunConfig of plain option structs, one per layer (data::DataOptions,
// fusion::ModelOptions, TrainSettings, eval::EvalOptions), which is all the layers below see.
// The schema's defaults are those structs' defaults. Errors are std::runtime_error naming the
// file and the JSON path, e.g.
//   configs/x.json: model.topologyy: unknown key (did you mean model.topology?)
//
// A new option: one struct field (its default) + one schema entry in config.cpp bound to it
// (type, range); docs/DEVELOPING.md has the recipe.
#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>
#include <vector>

#include "data/options.h"
#include "eval/options.h"
#include "fusion/model.h"
#include "nn/lr_schedule.h"
#include "nn/optim.h"

namespace roadfuse::train {

// train.loss and train.pos_weight.
struct LossOptions {
  std::string kind = "bce";  // "bce", "dice" or "bce_dice"
  double pos_weight = 1.0;   // BCE weight of road pixels
};

// The train section (train.*).
struct TrainSettings {
  int epochs = 60;
  int batch = 4;
  nn::OptimizerOptions optimizer;  // optimizer, lr, weight_decay, momentum, nesterov, betas, eps
  nn::ScheduleOptions schedule;    // schedule, step_size, gamma, power
  LossOptions loss;                // loss, pos_weight
  int early_stopping = 0;          // epochs without a better val MaxF before stopping; 0 = off
  int threads = 0;                 // 0 = --threads / $ROADFUSE_THREADS / all cores
  uint64_t seed = 0;               // initialisation, batch order, dropout
  int log_every = 10;              // steps between progress lines
  // "prior": a fresh run starts the head's bias at the logit of the training split's road share
  // (x pos_weight), so the first steps do not push every head weight negative; "init": keep
  // the layer's own initialisation (PyTorch's U(-1/sqrt(fan_in), 1/sqrt(fan_in))).
  std::string head_bias = "prior";
  // "fp32", or "bf16": mixed precision, the convs on AVX-512 BF16 (nn/precision.h); refused on a
  // CPU or build without it.
  std::string precision = "fp32";
  // "direct", "winograd" or "auto": the algorithm of the fp32 3x3 stride-1 convs
  // (nn/conv_algorithm.h); auto's per-layer choices go to <run>/conv_algorithms.json.
  std::string conv_algorithm = "direct";
  bool tensorboard = true;  // TensorBoard event files in <run>/tb/ (eval/tensorboard.h)
};

// A resolved, validated run config.
struct RunConfig {
  data::DataOptions data;
  fusion::ModelOptions model;  // model.* with data.inputs and train.seed
  TrainSettings train;
  eval::EvalOptions eval;
  // The resolved JSON the values above were read from: what config.resolved.json, checkpoints
  // and metrics.json record. To change a config, change this JSON and call run_config() again.
  nlohmann::json json;
};

// The resolved and typed config of `path` with `overrides` ("model.base=32") applied. Also
// refuses train.precision "bf16" where this build or CPU cannot run it (nn/precision.h).
RunConfig load_run_config(const std::string& path, const std::vector<std::string>& overrides = {});

// Validates a resolved (or partial) config, e.g. one read from checkpoint metadata, fills in
// every default and types it. `source_name` names it in error messages.
RunConfig run_config(const nlohmann::json& config, const std::string& source_name);

// The same as JSON (what load_run_config(...).json holds).
nlohmann::json load_config(const std::string& path,
                           const std::vector<std::string>& overrides = {});

// The same as JSON (what run_config(...).json holds).
nlohmann::json validate_config(const nlohmann::json& config, const std::string& source_name);

// Writes `config` pretty-printed (2-space indent, trailing newline) with nn::write_file_atomic.
void write_resolved_config(const std::string& path, const nlohmann::json& config);

// Applies one "a.b.c=value" override in place; the value is parsed as JSON, else taken as a
// string. Throws when the path is not in the schema (with a did-you-mean suggestion).
void apply_override(nlohmann::json& config, const std::string& assignment);

// The defaults of every schema key, as one config object.
nlohmann::json default_config();

// Deep merge: objects merge key by key, everything else (arrays included) is replaced.
void deep_merge(nlohmann::json& target, const nlohmann::json& patch);

// Levenshtein distance, used for "did you mean" suggestions.
int edit_distance(const std::string& a, const std::string& b);

// --- ablation grids (format in docs/CONFIG.md, "Grid files") ---

struct GridRun {
  std::string name;  // e.g. "cross_rgb_adi"
  RunConfig config;
};

// True when the JSON object is a grid file rather than a run config.
bool is_grid(const nlohmann::json& document);

// Expands a grid file into its runs, each resolved (with `overrides` applied to every run).
std::vector<GridRun> load_grid(const std::string& path,
                               const std::vector<std::string>& overrides = {});

// The conventional run name: "<topology>_<input>_<input>..." ("early_rgb_adi").
std::string run_name(const RunConfig& config);

}  // namespace roadfuse::train
