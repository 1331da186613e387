// `roadfuse eval`: scores a checkpoint on its test frames (or validation samples).
#include <cstdio>
#include <filesystem>
#include <memory>

#include "nn/atomic_file.h"
#include "train/apply/evaluate.h"
#include "train/apply/models.h"
#include "train/cli/cli.h"
#include "train/cli/options.h"
#include "train/core/outputs.h"
#include "train/runs/runs.h"

namespace {

struct EvalArgs {
  roadfuse::cli::ModelArgs models;
  std::string split = "test";
  bool bev = false;
  std::string out;
  bool strict = false;
  bool force = false;
};

void print_table(const char* view, const nlohmann::json& by_category) {
  std::printf("%-12s %-6s %7s %7s %7s %7s %7s %6s %7s\n", view, "cat", "MaxF", "AP", "PRE", "REC",
              "IoU", "thr", "frames");
  for (const auto& [cat, m] : by_category.items())
    std::printf("%-12s %-6s %7.2f %7.2f %7.2f %7.2f %7.2f %6.3f %7lld\n", "", cat.c_str(),
                100 * m.at("maxf").get<double>(), 100 * m.at("ap").get<double>(),
                100 * m.at("precision").get<double>(), 100 * m.at("recall").get<double>(),
                100 * m.at("iou").get<double>(), m.at("threshold").get<double>(),
                static_cast<long long>(m.at("frames").get<int64_t>()));
}

const roadfuse::cli::Registrar reg{"eval", 50, roadfuse::cli::Mpi::one_process, [](CLI::App& app) {
  auto a = std::make_shared<EvalArgs>();
  auto* cmd = app.add_subcommand(
      "eval",
      "Score a checkpoint with the KITTI devkit's metrics. --split test (default) scores the\n"
      "held-out test frames at full resolution, pooled per category, with overlays (TP green,\n"
      "FP blue, FN red) and a PR curve; --split val scores the run's validation samples at\n"
      "training resolution. The data config stored in the checkpoint is used; --set changes it.\n"
      "Example: roadfuse eval runs/demo_cv/fold_0/best.safetensors --bev");
  roadfuse::cli::add_model_options(cmd, a->models, /*one=*/true);
  cmd->add_option("--split", a->split, "test or val")->check(CLI::IsMember({"test", "val"}));
  cmd->add_flag("--bev", a->bev, "Also score in bird's-eye view (needs Tr_cam_to_road in calib)");
  cmd->add_option("--out", a->out, "Output folder (default <checkpoint folder>/eval_<split>)");
  roadfuse::cli::add_strict_flag(cmd, a->strict);
  roadfuse::cli::add_force_flag(cmd, a->force, "--out");
  cmd->callback([a] {
    using namespace roadfuse;
    const train::ModelSpec spec = cli::selected_models(a->models, "eval").front();
    train::LoadedModel loaded = train::load_model(spec, a->models.selection.overrides);
    train::RunConfig& run = loaded.run;
    run.data.strict = a->strict;
    fusion::FusionModel& model = *loaded.model;
    const train::RunState& state = loaded.state;
    const std::string out =
        a->out.empty()
            ? (std::filesystem::path(spec.checkpoint).parent_path() / ("eval_" + a->split)).string()
            : a->out;
    train::claim_output_folder(out, "--out", "eval", {run.data.root}, a->force);
    const train::Dataset dataset = train::open_dataset(run.data);
    nlohmann::json result;
    if (a->split == "test") {
      train::FrameScoring scoring;
      scoring.dataset_root = dataset.root;
      scoring.bev = a->bev;
      scoring.view = run.data.view;
      scoring.pictures = run.eval.pictures;
      scoring.pictures_dir = out + "/pictures";
      scoring.batch = run.train.batch;
      result = train::scores_to_json(train::score_frames(model, dataset.subset(dataset.test), scoring));
    } else {
      const std::vector<int64_t>& val =
          state.fold >= 0 ? dataset.fold_val.at(static_cast<std::size_t>(state.fold)) : dataset.val;
      train::FrameScores scores;
      train::evaluate_subset(model, dataset.subset(val), run.train.batch, run.train.loss,
                             scores.perspective);
      result = train::scores_to_json(scores);
      if (a->bev) std::fprintf(stderr, "eval: --bev applies to --split test only (validation samples are augmented)\n");
    }
    result["checkpoint"] = spec.checkpoint;
    result["split"] = a->split;
    nn::write_file_atomic(out + "/metrics.json", result.dump(2) + "\n");
    print_table("perspective", result.at("perspective"));
    if (result.contains("bev")) print_table("bev", result.at("bev"));
    std::printf("eval: metrics written to %s/metrics.json\n", out.c_str());
  });
}};

}  // namespace
