// `roadfuse robustness`: the corruption benchmark of checkpoints or of a run (train/apply/robustness.h).
#include <cstdio>
#include <filesystem>
#include <limits>
#include <memory>

#include "data/corruptions.h"
#include "train/cli/cli.h"
#include "train/cli/options.h"
#include "train/apply/robustness.h"

namespace {

struct RobustnessArgs {
  roadfuse::cli::ModelArgs models;
  std::string split = "test";
  std::string corruptions = "all";
  std::string severities = "1-5";
  uint64_t seed = 0;
  bool no_bev = false;
  std::string out;
  bool force = false;
};

std::string corruption_help() {
  std::string text;
  for (const auto& c : roadfuse::data::corruptions()) {
    text += "  " + std::string(c.name) + ": " + std::string(c.parameter) + " =";
    for (double v : c.severity) {
      char buf[32];
      std::snprintf(buf, sizeof buf, " %g", v);
      text += buf;
    }
    text += "\n";
  }
  return text;
}

const roadfuse::cli::Registrar reg{"robustness", 55, roadfuse::cli::Mpi::one_process, [](CLI::App& app) {
  auto a = std::make_shared<RobustnessArgs>();
  auto* cmd = app.add_subcommand(
      "robustness",
      "Score checkpoints on the test frames with their raw inputs corrupted (camera image, point\n"
      "cloud, calibration; before the LiDAR images are made), each corruption at severities 1-5,\n"
      "with the KITTI devkit's metrics, and write robustness.md/csv/json (models as rows; n/a\n"
      "where a model lacks the input a corruption changes), heatmap.png and contact_sheet.png.\n"
      "The clean column is what `roadfuse eval` reports. docs/ROBUSTNESS.md has the physics.\n"
      "Corruptions (parameter at severities 1..5):\n" + corruption_help() +
      "Example: roadfuse robustness --run runs/grid --corruptions night,beam_reduction --severities 1-5");
  roadfuse::cli::add_model_options(cmd, a->models);
  cmd->add_option("--split", a->split, "test (the held-out frames; validation samples are augmented)")
      ->check(CLI::IsMember({"test"}));
  cmd->add_option("--corruptions", a->corruptions, "all, or a comma-separated list of names");
  cmd->add_option("--severities", a->severities, "e.g. 1-5, 3 or 0,2,4 (0 is the identity)");
  cmd->add_option("--seed", a->seed, "Seed of the corruptions (default 0)")
      ->check(roadfuse::cli::whole_number_in(0, std::numeric_limits<long long>::max(), "a seed"));
  cmd->add_flag("--no-bev", a->no_bev, "Perspective view only");
  cmd->add_option("--out", a->out, "Output folder (default <run>/robustness, or robustness/)");
  roadfuse::cli::add_force_flag(cmd, a->force, "--out");
  cmd->callback([a] {
    using namespace roadfuse;
    const std::vector<train::ModelSpec> models = cli::selected_models(a->models, "robustness");
    train::RobustnessOptions options;
    options.corruptions = data::parse_corruption_list(a->corruptions, "--corruptions");
    options.severities = data::parse_severities(a->severities, "--severities");
    options.seed = a->seed;
    options.bev = !a->no_bev;
    options.overrides = a->models.selection.overrides;
    options.force = a->force;
    const std::string& run = a->models.selection.run;
    const std::string out = !a->out.empty() ? a->out
                            : run.empty()   ? std::string("robustness")
                                            : (std::filesystem::path(run) / "robustness").string();
    train::run_robustness(models, options, out);
    std::printf("robustness: %s/robustness.md, .csv, .json, heatmap.png, contact_sheet.png\n", out.c_str());
  });
}};

}  // namespace
