// `roadfuse ensemble`: merged confidence maps of several checkpoints (train/ensemble.h).
#include <cstdio>
#include <filesystem>
#include <memory>

#include "eval/ensemble.h"
#include "train/cli.h"
#include "train/ensemble.h"

namespace {

struct EnsembleArgs {
  std::vector<std::string> checkpoints;
  std::string run;
  int fold = 0;
  std::string method = "mean";
  std::string weights;
  int kernel_size = 5;
  double alpha = 0.1;
  std::string split = "test";
  bool bev = false;
  bool no_maps = false;
  std::string out;
  std::vector<std::string> overrides;
};

const roadfuse::cli::Registrar reg{"ensemble", 56, [](CLI::App& app) {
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
  cmd->add_option("checkpoint", a->checkpoints, "Member checkpoints (.safetensors)");
  cmd->add_option("--run", a->run,
                  "A cv run (every fold), a train run, or an ablate run (every model at --fold)");
  cmd->add_option("--fold", a->fold, "With an ablate --run: the fold of each model (default 0)");
  cmd->add_option("--method", a->method, "mean (default), weighted, max, logit_mean, vote, confidence");
  cmd->add_option("--weights", a->weights, "weighted: W1,W2,... (default: each member's validation MaxF)");
  cmd->add_option("--kernel-size", a->kernel_size, "confidence: the box filter's size, odd (default 5)");
  cmd->add_option("--alpha", a->alpha, "confidence: L_C = ceil(k/2)/k - alpha (default 0.1)");
  cmd->add_option("--split", a->split,
                  "test (default: the held-out frames) or val (the originals of the members' validation "
                  "split; a cv run's folds validate on different frames)")
      ->check(CLI::IsMember({"test", "val"}));
  cmd->add_flag("--bev", a->bev, "Also merge and score in the KITTI server's bird's-eye view");
  cmd->add_flag("--no-maps", a->no_maps, "Write the report only, not the merged PNGs");
  cmd->add_option("--set", a->overrides, "Override a key of every stored config: --set data.root=DIR");
  cmd->add_option("--out", a->out, "Output folder (default <run>/ensemble_<method>, or ensemble/)");
  cmd->callback([a] {
    using namespace roadfuse;
    if (a->checkpoints.empty() == a->run.empty())
      throw std::runtime_error("ensemble: give either checkpoints or --run (one of them)");
    train::EnsembleOptions options;
    options.merge.method = eval::parse_merge_method(a->method, "--method");
    if (!a->weights.empty()) {
      if (options.merge.method != eval::MergeMethod::Weighted)
        throw std::runtime_error("--weights: only --method weighted reads weights");
      options.merge.weights = cli::parse_number_list(a->weights, "--weights");
    }
    options.merge.kernel_size = a->kernel_size;
    options.merge.alpha = a->alpha;
    options.bev = a->bev;
    options.write_maps = !a->no_maps;
    options.overrides = a->overrides;
    options.split = a->split;
    const std::vector<train::EnsembleMember> members =
        a->run.empty() ? train::ensemble_members_of_checkpoints(a->checkpoints)
                       : train::ensemble_members_of_run(a->run, a->fold);
    const std::string out = !a->out.empty() ? a->out
                            : a->run.empty()
                                ? std::string("ensemble")
                                : (std::filesystem::path(a->run) / ("ensemble_" + a->method)).string();
    const nlohmann::json report = train::run_ensemble(members, options, out);
    const auto& all = report.at("ensemble").at("scores").at("perspective").at("all");
    const auto& mean = report.at("mean_of_members").at("perspective").at("all");
    std::printf("ensemble: %zu members, %s: %s MaxF %.2f %% (members' mean %.2f %%); %s/ensemble.md\n",
                report.at("members").size(), a->method.c_str(), a->split.c_str(), 100 * all.at("maxf").get<double>(),
                100 * mean.at("maxf").get<double>(), out.c_str());
  });
}};

}  // namespace
