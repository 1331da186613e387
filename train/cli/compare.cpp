// `roadfuse compare`: cv runs made separately, with which differences are real (train/runs/compare.h).
#include <cstdio>
#include <memory>

#include "train/cli/cli.h"
#include "train/cli/options.h"
#include "train/core/outputs.h"
#include "train/runs/compare.h"

namespace {

struct CompareArgs {
  std::vector<std::string> runs;
  std::string out = "compare";
  bool force = false;
};

const roadfuse::cli::Registrar reg{"compare", 43, roadfuse::cli::Mpi::one_process, [](CLI::App& app) {
  auto a = std::make_shared<CompareArgs>();
  auto* cmd = app.add_subcommand(
      "compare",
      "Compare cv runs made separately on the same folds and test frames: the summary table (best\n"
      "mean in bold among models that did not collapse) and, for every pair, the mean difference\n"
      "of test MaxF with its 95 % interval, a paired t-test and a Wilcoxon signed-rank test across\n"
      "folds, and a paired bootstrap over test frames (docs/STATISTICS.md). Runs whose folds or\n"
      "test frames differ are refused. Writes <out>/compare.md, .csv, .json, .tex and report.html\n"
      "(with the runs' learning curves, PR curves and overlays, read from their folders).\n"
      "Example: roadfuse compare runs/early_rgb_adi runs/cross_rgb_adi --out runs/compare");
  cmd->add_option("run", a->runs, "cv run folders (two or more)")->required()->expected(2, -1);
  cmd->add_option("--out", a->out, "Output folder (default compare/)");
  roadfuse::cli::add_force_flag(cmd, a->force, "--out");
  cmd->callback([a] {
    // Not into a run folder or any other folder of files compare did not write (train/core/outputs.h).
    roadfuse::train::check_output_folder(a->out, "--out", "compare", {}, a->force);
    roadfuse::train::compare_runs(a->runs, a->out);
    roadfuse::train::mark_output_folder(a->out, "--out", "compare");
    std::printf("compare: %zu runs; %s/compare.md\n", a->runs.size(), a->out.c_str());
  });
}};

}  // namespace
