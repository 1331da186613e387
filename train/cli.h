#pragma once
// Subcommand registration for the `roadfuse` binary.
//
// Each train/cli_<name>.cpp defines one subcommand and registers it with a file-scope
//   static const roadfuse::cli::Registrar reg{"name", order, [](CLI::App& app) { ... }};
// The setup function adds the subcommand to `app` and sets its callback. Callbacks report
// failures by throwing (std::runtime_error with a message naming the file and field);
// main() prints "roadfuse: error: <message>" and exits with status 1.
#include <CLI/CLI.hpp>

#include <functional>
#include <string>
#include <vector>

namespace roadfuse::cli {

using Setup = std::function<void(CLI::App& app)>;

struct Registrar {
  // `order` sorts the subcommands in --help (smaller first).
  Registrar(std::string name, int order, Setup setup);
};

// Thrown by a callback to end the program with `code` after it has said why (e.g. 130 after
// an interrupted training run that wrote its checkpoint).
struct ExitCode {
  int code;
};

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

// "0.9,1,2.5" -> {0.9, 1, 2.5}: one number per member for --weights and --thresholds; throws
// naming `what` and the item that is not a number.
std::vector<double> parse_number_list(const std::string& text, const std::string& what);

// --strict, for the subcommands that read frames: a frame without LiDAR coverage (no point, or
// fewer than 3 in the image) is an error when the inputs use LiDAR, instead of a warning.
CLI::Option* add_strict_flag(CLI::App* cmd, bool& strict);

// After a run: ends the program with 128 + signal when it was interrupted (the run has saved
// what it had; re-running continues it).
void exit_if_interrupted();

// Thread count from --threads (0 = from ROADFUSE_THREADS or all cores); applied before callbacks.
int& threads_option();

}  // namespace roadfuse::cli
