#pragma once
// Run configs: JSON files with sections data, model, train, eval (schema: docs/CONFIG.md).
//
// load_config resolves a file: "base" inheritance (paths relative to the file, deep merge,
// cycles rejected), then `--set a.b=v` overrides, then validation against the schema, then
// every default filled in. Every consumer reads the resolved JSON, so defaults live only in
// config.cpp. Errors are std::runtime_error naming the file and the JSON path, e.g.
//   configs/x.json: model.topologyy: unknown key (did you mean model.topology?)
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace roadfuse::fusion {

// The resolved config of `path` with `overrides` ("model.base=32") applied.
nlohmann::json load_config(const std::string& path,
                           const std::vector<std::string>& overrides = {});

// Validates an already resolved (or partial) config, e.g. one read from checkpoint metadata,
// and returns it with every default filled in. `source_name` names it in error messages.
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
  std::string name;        // e.g. "cross_rgb_adi"
  nlohmann::json config;   // resolved
};

// True when the JSON object is a grid file rather than a run config.
bool is_grid(const nlohmann::json& document);

// Expands a grid file into its runs, each resolved (with `overrides` applied to every run).
std::vector<GridRun> load_grid(const std::string& path,
                               const std::vector<std::string>& overrides = {});

// The conventional run name: "<topology>_<input>_<input>..." ("early_rgb_adi").
std::string run_name(const nlohmann::json& resolved_config);

}  // namespace roadfuse::fusion
