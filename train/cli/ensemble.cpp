// `roadfuse ensemble`: merged confidence maps of several checkpoints (train/apply/ensemble.h).
#include <cstdio>
#include <filesystem>
#include <memory>

#include "eval/ensemble.h"
#include "train/cli/cli.h"
#include "train/cli/options.h"
#include "train/apply/ensemble.h"

namespace {

struct EnsembleArgs {
  roadfuse::cli::ModelArgs models;
  roadfuse::cli::MergeArgs merge;
  std::string split = "test";
  bool bev = false;
  bool no_maps = false;
  std::string out;
  bool force = false;
};

const roadfuse::cli::Registrar reg{"ensemble", 56, roadfuse::cli::Mpi::one_process, [](CLI::App& app) {
  auto a = std::make_shared<EnsembleArgs>();
  std::string methods;
  for (const auto& m : roadfuse::eval::merge_method_names()) methods += (methods.empty() ? "" : ", ") + m;
  auto* cmd = app.add_subcommand(
      "ensemble",
      "Merge the road confidence maps of several checkpoints (the folds of a cv run, or models\n"
      "of different topologies and inputs) frame by frame on the test (or val) split, and score the\n"
      "merged map against every member with the KITTI devkit's metrics. Writes\n"
      "<out>/ensemble.md/csv/json and the merged probability PNGs (<out>/um_road_000000.png...;\n"
      "with --bev also merged after the BEV transform, <out>/bev/).\n"
      "Methods (eval/ensemble.h has the formulas): " + methods + ".\n"
      "vote and confidence use each member's MaxF threshold on these frames; confidence is the\n"
      "multi-source merging: AND of the members' road maps smoothed by a kernel_size box filter,\n"
      "plus the non-intersection zone at ceil(k/2)/k - alpha, with its indices I1 and I2.\n"
      "Example: roadfuse ensemble --run runs/demo_cv --method confidence --bev");
  roadfuse::cli::add_model_options(cmd, a->models);
  roadfuse::cli::add_merge_options(cmd, a->merge, /*with_thresholds=*/false);
  cmd->add_option("--split", a->split,
                  "test (default: the held-out frames) or val (the originals of the members' validation "
                  "split; a cv run's folds validate on different frames)")
      ->check(CLI::IsMember({"test", "val"}));
  cmd->add_flag("--bev", a->bev, "Also merge and score in the KITTI server's bird's-eye view");
  cmd->add_flag("--no-maps", a->no_maps, "Write the report only, not the merged PNGs");
  cmd->add_option("--out", a->out, "Output folder (default <run>/ensemble_<method>, or ensemble/)");
  roadfuse::cli::add_force_flag(cmd, a->force, "--out");
  cmd->callback([a] {
    using namespace roadfuse;
    const std::vector<train::ModelSpec> members = cli::selected_models(a->models, "ensemble");
    train::EnsembleOptions options;
    options.merge = cli::merge_options(a->merge, members.size());
    options.bev = a->bev;
    options.write_maps = !a->no_maps;
    options.overrides = a->models.selection.overrides;
    options.split = a->split;
    options.force = a->force;
    const std::string& run = a->models.selection.run;
    const std::string out = !a->out.empty() ? a->out
                            : run.empty()   ? std::string("ensemble")
                                            : (std::filesystem::path(run) / ("ensemble_" + a->merge.method)).string();
    const nlohmann::json report = train::run_ensemble(members, options, out);
    const auto& all = report.at("ensemble").at("scores").at("perspective").at("all");
    const auto& mean = report.at("mean_of_members").at("perspective").at("all");
    std::printf("ensemble: %zu members, %s: %s MaxF %.2f %% (members' mean %.2f %%); %s/ensemble.md\n",
                report.at("members").size(), a->merge.method.c_str(), a->split.c_str(), 100 * all.at("maxf").get<double>(),
                100 * mean.at("maxf").get<double>(), out.c_str());
  });
}};

}  // namespace
