// `roadfuse train`: one training run from a config.
#include <cstdio>
#include <limits>
#include <memory>

#include "train/core/config.h"
#include "train/cli/cli.h"
#include "train/cli/options.h"
#include "train/core/interrupt.h"
#include "train/runs/runs.h"

namespace {

struct TrainArgs : roadfuse::cli::RunArgs {
  int fold = -1;
  bool resume = false;
};

const roadfuse::cli::Registrar reg{"train", 40, roadfuse::cli::Mpi::ranks, [](CLI::App& app) {
  auto a = std::make_shared<TrainArgs>();
  auto* cmd = app.add_subcommand(
      "train",
      "Train one model from a config: validation MaxF every epoch, best and last checkpoints,\n"
      "logs, then the best checkpoint scored on the held-out test frames (metrics.json).\n"
      "Ctrl-C writes a checkpoint and exits; --resume continues with the same numbers.\n"
      "Example: roadfuse train configs/demo/early_rgb_adi.json --set train.epochs=4 --out runs/try");
  roadfuse::cli::add_run_options(cmd, *a, "Config file (JSON, see docs/CONFIG.md)", "model.base=32",
                                 "Run folder (default runs/<topology>_<inputs>[_fold<K>])");
  cmd->add_option("--fold", a->fold,
                  "Cross-validation fold K to train (0-based); default: the plain train/val split")
      ->check(roadfuse::cli::whole_number_in(0, std::numeric_limits<int>::max(), "a fold number"));
  cmd->add_flag("--resume", a->resume, "Continue the interrupted run in --out");
  cmd->callback([a] {
    using namespace roadfuse;
    train::RunConfig config = train::load_run_config(a->input, a->overrides);
    config.data.strict = a->strict;
    const std::string name = train::run_name(config);
    const std::string out =
        a->out.empty() ? "runs/" + name + (a->fold >= 0 ? "_fold" + std::to_string(a->fold) : "")
                       : a->out;
    const train::Dataset dataset = train::open_dataset(config.data);
    // Under mpirun: data parallel over every rank (train/core/trainer.h).
    const train::RunOutcome r = train::run_training(
        config, dataset, a->fold, out, a->resume,
        a->fold >= 0 ? "fold " + std::to_string(a->fold) : std::string("train"), train::world());
    if (r.training.interrupted) throw cli::ExitCode{128 + train::interrupt_signal()};
    if (!train::world().is_root()) return;  // rank 0 scored the run
    const auto& all = r.test_scores.at("perspective").at("all");
    std::printf("%s: best val MaxF %.2f %% (epoch %d); test MaxF %.2f %%, PRE %.2f %%, REC %.2f %%\n",
                out.c_str(), 100 * r.training.best_val_maxf, r.training.best_epoch + 1,
                100 * all.at("maxf").get<double>(), 100 * all.at("precision").get<double>(),
                100 * all.at("recall").get<double>());
    // The BEV scores: a model trained in bird's-eye view is scored there natively (the line above
    // is its output warped back to the image), a perspective one after the devkit's warp.
    if (r.test_scores.contains("bev") && r.test_scores.at("bev").contains("all")) {
      const auto& bev = r.test_scores.at("bev").at("all");
      std::printf("%s: test BEV MaxF %.2f %%, PRE %.2f %%, REC %.2f %% (%s)\n", out.c_str(),
                  100 * bev.at("maxf").get<double>(), 100 * bev.at("precision").get<double>(),
                  100 * bev.at("recall").get<double>(),
                  config.data.view == "bev" ? "trained in BEV, scored natively; its perspective scores are the way back"
                                            : "perspective output warped to BEV as the devkit does");
    }
  });
}};

}  // namespace
