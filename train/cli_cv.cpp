// `roadfuse cv`: k-fold cross-validation of one config, with the fold-wise report.
#include <cstdio>
#include <memory>

#include "fusion/config.h"
#include "train/cli.h"
#include "train/interrupt.h"
#include "train/runs.h"

namespace {

struct CvArgs {
  std::string config;
  std::vector<std::string> overrides;
  std::string out;
};

const roadfuse::cli::Registrar reg{"cv", 41, [](CLI::App& app) {
  auto a = std::make_shared<CvArgs>();
  auto* cmd = app.add_subcommand(
      "cv",
      "Cross-validate one config: fold K trains on the other folds' frames, selects its best\n"
      "epoch by fold K's frames and scores the held-out test frames. Writes <out>/fold_<K>/ and\n"
      "<out>/report.{md,csv,json} (per fold, then mean, std and CV = std/mean x 100).\n"
      "Re-running skips finished folds and resumes an interrupted one.\n"
      "Example: roadfuse cv configs/demo/early_rgb_adi.json --out runs/demo_cv");
  cmd->add_option("config", a->config, "Config file (JSON, see docs/CONFIG.md)")->required();
  cmd->add_option("--set", a->overrides, "Override a config key: --set data.folds=3 (repeatable)");
  cmd->add_option("--out", a->out, "Output folder (default runs/<topology>_<inputs>_cv)");
  cmd->callback([a] {
    using namespace roadfuse;
    const nlohmann::json config = fusion::load_config(a->config, a->overrides);
    const std::string name = fusion::run_name(config);
    const std::string out = a->out.empty() ? "runs/" + name + "_cv" : a->out;
    train::run_cross_validation(config, out, name);
    if (train::interrupt_requested()) throw cli::ExitCode{128 + train::interrupt_signal()};
    std::printf("cv: report written to %s/report.md\n", out.c_str());
  });
}};

}  // namespace
