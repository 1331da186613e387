#pragma once
// The option groups that several subcommands share, so each option is spelt, checked and
// documented once:
// - run options (train, cv, ablate, prepare): the config or grid, --set, --out, --strict;
// - model options (eval, predict, ensemble, robustness, export): checkpoints or --run with
//   --fold and --allow-partial (train/apply/models.h says what a run folder means), and --set;
// - merge options (predict, ensemble): --method, --weights, --kernel-size, --alpha and, where a
//   command reads them, --thresholds;
// - global options (--threads), which main() adds to the program and to every subcommand.
#include <CLI/CLI.hpp>

#include <string>
#include <vector>

#include "eval/ensemble.h"
#include "train/apply/models.h"

namespace roadfuse::cli {

// The arguments of a subcommand that runs a config or a grid: the file, --set, --out.
struct RunArgs {
  std::string input;                   // the config or grid file
  std::vector<std::string> overrides;  // --set KEY=VALUE, in order
  std::string out;                     // --out, "" for the subcommand's default
  bool grid = false;                   // the positional is named "grid" rather than "config"
  bool strict = false;                 // --strict: a frame without LiDAR coverage is an error
  std::string input_name() const { return grid ? "grid" : "config"; }
};
void add_run_options(CLI::App* cmd, RunArgs& args, const std::string& input_help,
                     const std::string& set_example, const std::string& out_help);

// --strict, for the subcommands that read frames: a frame without LiDAR coverage (no point, or
// fewer than 3 in the image) is an error when the inputs use LiDAR, instead of a warning.
CLI::Option* add_strict_flag(CLI::App* cmd, bool& strict);

// Checkpoints (positional) or --run DIR [--fold K] [--allow-partial], and --set. With `one`, a
// single model: one checkpoint, or --run naming one (a train run, or a cv run with --fold).
struct ModelArgs {
  train::ModelSelection selection;
  bool one = false;
};
void add_model_options(CLI::App* cmd, ModelArgs& args, bool one = false);
// The models named, checked (train::select_models); with `one`, exactly one.
std::vector<train::ModelSpec> selected_models(const ModelArgs& args, const std::string& command);

struct MergeArgs {
  std::string method = "mean";
  std::string weights;     // "W1,W2,..."
  std::string thresholds;  // "K1,K2,..."
  int kernel_size = 5;
  double alpha = 0.1;
};
void add_merge_options(CLI::App* cmd, MergeArgs& args, bool with_thresholds);
// The merge options they give, checked against the method: --weights only with weighted (finite,
// >= 0, not all 0), --thresholds only with vote or confidence (bytes 0..255), one per model when
// `models` > 1. Empty weights or thresholds are filled by the command (train/apply/predict.h).
eval::MergeOptions merge_options(const MergeArgs& args, std::size_t models);

// "0.9,1,2.5" -> {0.9, 1, 2.5}: one number per member for --weights and --thresholds; throws
// naming `what` and the item that is not a finite number.
std::vector<double> parse_number_list(const std::string& text, const std::string& what);

// A check that says in words what an integer option expects: "expected a fold number: a whole
// number from 0 up, got \"-1\"".
CLI::Validator whole_number_in(long long low, long long high, const std::string& what);
// The same for a real-valued option: "expected an azimuth field in degrees: a number from 1 to
// 360, got \"400\"" (NaN and infinities are refused too).
CLI::Validator number_in(double low, double high, const std::string& what);
// Every numeric option of every subcommand is checked by one of the two, so that each says in
// words what it expects (not CLI11's "Value 0 not in range 0.000000 to 1.8e308").

// --force: replace an existing output that the command did not write (train/core/outputs.h).
CLI::Option* add_force_flag(CLI::App* cmd, bool& force, const std::string& what);

// --threads N (0 = $ROADFUSE_THREADS, else all cores, or under MPI each rank's share).
int& threads_option();
void add_global_options(CLI::App* cmd);

}  // namespace roadfuse::cli
