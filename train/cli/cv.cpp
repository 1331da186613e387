// `roadfuse cv`: k-fold cross-validation of one config, with the fold-wise report.
#include <cstdio>
#include <memory>

#include "train/core/config.h"
#include "train/cli/cli.h"
#include "train/cli/options.h"
#include "train/runs/runs.h"

namespace {

const roadfuse::cli::Registrar reg{"cv", 41, roadfuse::cli::Mpi::ranks, [](CLI::App& app) {
  auto a = std::make_shared<roadfuse::cli::RunArgs>();
  auto* cmd = app.add_subcommand(
      "cv",
      "Cross-validate one config: fold K trains on the other folds' frames, selects its best\n"
      "epoch by fold K's frames and scores the held-out test frames. Writes <out>/fold_<K>/ and\n"
      "<out>/report.{md,csv,json} (per fold, then mean, std and CV = std/mean x 100).\n"
      "Re-running skips finished folds and resumes an interrupted one; a folder trained with\n"
      "another data or train config (other than data.root, data.cache_dir, train.threads,\n"
      "train.log_every) or another architecture is refused, naming the key.\n"
      "Example: roadfuse cv configs/demo/early_rgb_adi.json --out runs/demo_cv");
  roadfuse::cli::add_run_options(cmd, *a, "Config file (JSON, see docs/CONFIG.md)", "data.folds=3",
                                 "Output folder (default runs/<topology>_<inputs>_cv)");
  cmd->callback([a] {
    using namespace roadfuse;
    train::RunConfig config = train::load_run_config(a->input, a->overrides);
    config.data.strict = a->strict;
    const std::string name = train::run_name(config);
    const std::string out = a->out.empty() ? "runs/" + name + "_cv" : a->out;
    train::run_cross_validation(config, out, name);
    cli::exit_if_interrupted();
    if (!train::world().is_root()) return;  // rank 0 wrote the report
    std::printf("cv: report written to %s/report.md\n", out.c_str());
  });
}};

}  // namespace
