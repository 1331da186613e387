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

namespace roadfuse::cli {

using Setup = std::function<void(CLI::App& app)>;

// Whether a subcommand knows about MPI ranks. Under mpirun, one that does not is refused: every
// rank would write the same files.
enum class Mpi { one_process, ranks };

struct Registrar {
  // `order` sorts the subcommands in --help (smaller first).
  Registrar(std::string name, int order, Mpi mpi, Setup setup);
};

// Thrown by a callback to end the program with `code` after it has said why (e.g. 130 after
// an interrupted training run that wrote its checkpoint).
struct ExitCode {
  int code;
};

// After a run: ends the program with 128 + signal when it was interrupted (the run has saved
// what it had; re-running continues it).
void exit_if_interrupted();

}  // namespace roadfuse::cli
