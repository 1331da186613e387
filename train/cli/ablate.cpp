// `roadfuse ablate`: cross-validation of every model of a grid, as one table.
#include <cstdio>
#include <memory>

#include "train/cli/cli.h"
#include "train/cli/options.h"
#include "train/runs/runs.h"

namespace {

const roadfuse::cli::Registrar reg{"ablate", 42, roadfuse::cli::Mpi::ranks, [](CLI::App& app) {
  auto a = std::make_shared<roadfuse::cli::RunArgs>();
  a->grid = true;
  auto* cmd = app.add_subcommand(
      "ablate",
      "Cross-validate every model of a grid file (topologies x input combinations, see\n"
      "docs/CONFIG.md) and write the table <out>/ablation.{md,csv,json}, shaped like the thesis'\n"
      "Table 4.1. Finished runs are skipped, so an interrupted ablation continues where it\n"
      "stopped; a failed run is reported and the others go on.\n"
      "Example: roadfuse ablate configs/demo/grid.json --out runs/demo_grid");
  roadfuse::cli::add_run_options(cmd, *a, "Grid file (JSON)", "train.epochs=2 (every run)",
                                 "Output folder (default runs/ablation)");
  cmd->callback([a] {
    using namespace roadfuse;
    const std::string out = a->out.empty() ? "runs/ablation" : a->out;
    const int failed = train::run_ablation(a->input, a->overrides, out, a->strict);
    cli::exit_if_interrupted();
    if (!train::world().is_root()) return;  // rank 0 wrote the table
    std::printf("ablate: table written to %s/ablation.md (%d failed run%s)\n", out.c_str(), failed,
                failed == 1 ? "" : "s");
    if (failed > 0) throw cli::ExitCode{1};
  });
}};

}  // namespace
