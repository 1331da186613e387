// The option groups that several subcommands share (train/cli/options.h).
#include "train/cli/options.h"

#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "nn/threads.h"
#include "train/cli/cli.h"
#include "train/core/interrupt.h"

namespace roadfuse::cli {

CLI::Validator whole_number_in(long long low, long long high, const std::string& what) {
  const std::string expected = what + ": a whole number from " + std::to_string(low) +
                               (high >= std::numeric_limits<int>::max() ? " up" : " to " + std::to_string(high));
  return CLI::Validator(
      [low, high, expected](std::string& text) -> std::string {
        std::size_t used = 0;
        long long v = 0;
        try {
          v = std::stoll(text, &used);
        } catch (const std::exception&) {
          used = 0;
        }
        if (used == 0 || used != text.size() || v < low || v > high) return "expected " + expected + ", got \"" + text + "\"";
        return "";
      },
      "", "whole_number_in");
}

namespace {
std::string number_text(double v) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%g", v);
  return buffer;
}
}  // namespace

CLI::Validator number_in(double low, double high, const std::string& what) {
  const std::string expected = what + ": a number from " + number_text(low) +
                               (std::isinf(high) ? " up" : " to " + number_text(high));
  return CLI::Validator(
      [low, high, expected](std::string& text) -> std::string {
        std::size_t used = 0;
        double v = 0;
        try {
          v = std::stod(text, &used);
        } catch (const std::exception&) {
          used = 0;
        }
        if (used == 0 || used != text.size() || !std::isfinite(v) || v < low || v > high)
          return "expected " + expected + ", got \"" + text + "\"";
        return "";
      },
      "", "number_in");
}

void add_run_options(CLI::App* cmd, RunArgs& args, const std::string& input_help,
                     const std::string& set_example, const std::string& out_help) {
  cmd->add_option(args.input_name(), args.input, input_help)->required();
  cmd->add_option("--set", args.overrides, "Override a config key: --set " + set_example + " (repeatable)");
  cmd->add_option("--out", args.out, out_help);
  add_strict_flag(cmd, args.strict);
}

CLI::Option* add_strict_flag(CLI::App* cmd, bool& strict) {
  return cmd->add_flag("--strict", strict,
                       "Refuse a frame without LiDAR coverage (0 points, or fewer than 3 in the "
                       "image) when the inputs use LiDAR; default: a warning naming the frame");
}

CLI::Option* add_force_flag(CLI::App* cmd, bool& force, const std::string& what) {
  return cmd->add_flag("--force", force,
                       "Write even where " + what + " holds files this command did not write (never "
                       "inside a dataset's training/ or testing/)");
}

void add_model_options(CLI::App* cmd, ModelArgs& args, bool one) {
  args.one = one;
  train::ModelSelection& s = args.selection;
  cmd->add_option("checkpoint", s.checkpoints, one ? "Model checkpoint (.safetensors)" : "Model checkpoints (.safetensors)");
  cmd->add_option("--run", s.run,
                  one ? "A run folder naming one model: a train run, or a cv run with --fold"
                      : "A run folder: a train run, every fold of a cv run, or every model's folds of an "
                        "ablate run (each must be finished)");
  cmd->add_option("--fold", s.fold, "With --run: only this fold (of every model of an ablate run)")
      ->check(whole_number_in(0, std::numeric_limits<int>::max(), "a fold number"));
  cmd->add_flag("--allow-partial", s.allow_partial,
                "With --run: leave out missing or unfinished folds (named in a warning) instead of refusing");
  cmd->add_option("--set", s.overrides, "Override a key of every stored config: --set data.root=DIR (repeatable)");
}

std::vector<train::ModelSpec> selected_models(const ModelArgs& args, const std::string& command) {
  std::vector<train::ModelSpec> models = train::select_models(args.selection, command);
  if (args.one && models.size() != 1)
    throw std::runtime_error(command + ": takes one model; " + args.selection.run + " holds " +
                             std::to_string(models.size()) + " (pick one with --fold K)");
  return models;
}

void add_merge_options(CLI::App* cmd, MergeArgs& args, bool with_thresholds) {
  std::string methods;
  for (const auto& m : eval::merge_method_names()) methods += (methods.empty() ? "" : ", ") + m;
  cmd->add_option("--method", args.method, "Several models: how their maps merge: " + methods + " (default mean)");
  cmd->add_option("--weights", args.weights, "weighted: W1,W2,... (default: each model's validation MaxF)");
  if (with_thresholds)
    cmd->add_option("--thresholds", args.thresholds,
                    "vote, confidence: each model's road threshold byte K1,K2,... (default: its test MaxF "
                    "threshold from the metrics.json beside it)");
  cmd->add_option("--kernel-size", args.kernel_size, "confidence: the box filter's size, odd (default 5)")
      ->check(whole_number_in(1, 255, "a box filter size (odd)"));
  cmd->add_option("--alpha", args.alpha, "confidence: L_C = ceil(k/2)/k - alpha (default 0.1)")
      ->check(number_in(0, 1, "the confidence margin alpha"));
}

eval::MergeOptions merge_options(const MergeArgs& args, std::size_t models) {
  eval::MergeOptions merge;
  merge.method = eval::parse_merge_method(args.method, "--method");
  merge.kernel_size = args.kernel_size;
  merge.alpha = args.alpha;
  if (!args.weights.empty()) {
    if (merge.method != eval::MergeMethod::Weighted)
      throw std::runtime_error("--weights: only --method weighted reads weights");
    merge.weights = parse_number_list(args.weights, "--weights");
  }
  if (!args.thresholds.empty()) {
    if (!eval::merge_uses_thresholds(merge.method))
      throw std::runtime_error("--thresholds: only --method vote and confidence read thresholds");
    for (double t : parse_number_list(args.thresholds, "--thresholds")) {
      if (t != std::floor(t) || t < 0 || t > 255)
        throw std::runtime_error("--thresholds: " + std::to_string(t) + " is not a byte 0..255");
      merge.thresholds.push_back(static_cast<int>(t));
    }
  }
  if (models > 1) {
    eval::MergeOptions check = merge;  // what the command fills in later passes the same checks
    if (check.weights.empty()) check.weights.assign(models, 1.0);
    if (check.thresholds.empty()) check.thresholds.assign(models, 128);
    eval::check_merge_options(check, models);
  }
  return merge;
}

void exit_if_interrupted() {
  if (train::interrupt_requested()) throw ExitCode{128 + train::interrupt_signal()};
}

std::vector<double> parse_number_list(const std::string& text, const std::string& what) {
  std::vector<double> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    std::size_t used = 0;
    double v = 0;
    try {
      v = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != item.size() || !std::isfinite(v))
      throw std::runtime_error(what + ": \"" + item + "\" is not a finite number (one per model, comma-separated)");
    out.push_back(v);
  }
  return out;
}

int& threads_option() {
  static int threads = 0;
  return threads;
}

void add_global_options(CLI::App* cmd) {
  cmd->add_option("--threads", threads_option(),
                  "Worker threads, 1..1024 (default: $ROADFUSE_THREADS, else all cores; under MPI each "
                  "rank's share); before or after the subcommand")
      ->check(whole_number_in(0, nn::kMaxThreads, "a thread count (0: the default)"));
}

}  // namespace roadfuse::cli
