// `roadfuse predict`: applies one checkpoint, or several merged into one map, to the frames of a
// KITTI layout folder (train/apply/predict.h).
#include <algorithm>
#include <cstdio>
#include <memory>

#include "train/apply/predict.h"
#include "train/cli/cli.h"
#include "train/cli/options.h"

namespace {

struct PredictArgs {
  roadfuse::cli::ModelArgs models;
  roadfuse::cli::MergeArgs merge;
  roadfuse::train::PredictOptions options;
  std::string parallel = "frames";
};

double quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5)];
}

const roadfuse::cli::Registrar reg{"predict", 51, roadfuse::cli::Mpi::one_process, [](CLI::App& app) {
  auto a = std::make_shared<PredictArgs>();
  roadfuse::train::PredictOptions& o = a->options;
  auto* cmd = app.add_subcommand(
      "predict",
      "Apply a checkpoint, or several merged into one map, to every frame of DIR/<split>\n"
      "(image_2, calib, velodyne): writes an 8-bit road probability PNG per frame, named as the\n"
      "KITTI devkit and server expect (<out>/um_road_000000.png), and an overlay\n"
      "(<out>/overlay/<id>.png, road >= 0.5 in green). With --bev also <out>/bev/um_road_000000.png,\n"
      "the KITTI server's bird's-eye view (the devkit's transform, as `score --bev`; for a\n"
      "submission, zip the files of <out>/bev/). Several checkpoints (or --run) are merged with\n"
      "--method as in `roadfuse ensemble` (in BEV after the transform).\n"
      "A model trained in bird's-eye view (data.view \"bev\") writes its output as the BEV image\n"
      "directly, and its perspective PNG through the way back (road plane to image).\n"
      "`roadfuse score --pred <out> --kitti DIR` then scores them where ground truth exists.\n"
      "Example: roadfuse predict --run runs/demo_cv --kitti data_road --split testing --bev --out runs/sub");
  roadfuse::cli::add_model_options(cmd, a->models);
  cmd->add_option("--kitti", o.kitti, "KITTI road layout folder")->required();
  cmd->add_option("--split", o.split, "training or testing (default testing)")
      ->check(CLI::IsMember({"training", "testing"}));
  cmd->add_option("--out", o.out, "Output folder")->required();
  roadfuse::cli::add_merge_options(cmd, a->merge, /*with_thresholds=*/true);
  cmd->add_flag("--bev", o.bev, "Also write the bird's-eye-view images (<out>/bev/) the KITTI server scores");
  cmd->add_flag("--save-arrays", o.save_arrays,
                "One checkpoint: also write <out>/arrays/<id>_input.npy (the network input [1, C, h, w],\n"
                "data.inputs in order) and <id>_probability.npy (sigmoid of the logits, [h, w] at the\n"
                "model's size, before the resize to the frame), to check another runtime against roadfuse");
  cmd->add_option("--parallel", a->parallel,
                  "With several --threads: frames (default) runs that many frames at once, each on one\n"
                  "core with its own copy of the models (the most frames/s; the same bytes as --threads 1);\n"
                  "network runs one frame at a time with the network on every thread (the lowest latency)")
      ->check(CLI::IsMember({"frames", "network"}));
  roadfuse::cli::add_strict_flag(cmd, o.strict);
  roadfuse::cli::add_force_flag(cmd, o.force, "--out");
  cmd->callback([a] {
    using namespace roadfuse;
    const std::vector<train::ModelSpec> models = cli::selected_models(a->models, "predict");
    train::PredictOptions options = a->options;
    options.overrides = a->models.selection.overrides;
    options.merge = cli::merge_options(a->merge, models.size());
    options.parallel_frames = a->parallel == "frames";
    const train::PredictSummary s = train::run_predict(models, options);
    std::vector<double> total(s.frames);
    for (std::size_t i = 0; i < s.frames; ++i) total[i] = s.read[i] + s.lidar[i] + s.network[i] + s.write[i];
    const std::string how = s.workers > 1 ? std::to_string(s.workers) + " frames in parallel, 1 thread each"
                                          : std::to_string(s.threads) + " thread(s), one frame at a time";
    std::printf("predict: latency per frame in ms, median / p95 (%s): read %.1f / %.1f, LiDAR images "
                "%.1f / %.1f, network %.1f / %.1f, write %.1f / %.1f, total %.1f / %.1f; %.1f frames/s\n",
                how.c_str(), 1e3 * quantile(s.read, 0.5), 1e3 * quantile(s.read, 0.95),
                1e3 * quantile(s.lidar, 0.5), 1e3 * quantile(s.lidar, 0.95), 1e3 * quantile(s.network, 0.5),
                1e3 * quantile(s.network, 0.95), 1e3 * quantile(s.write, 0.5), 1e3 * quantile(s.write, 0.95),
                1e3 * quantile(total, 0.5), 1e3 * quantile(total, 0.95), static_cast<double>(s.frames) / s.wall_seconds);
    std::printf("predict: wrote %zu probability PNGs%s to %s%s\n", s.frames, options.bev ? " and BEV images" : "",
                options.out.c_str(),
                s.models > 1 ? (" (" + std::to_string(s.models) + " members, " + a->merge.method + ")").c_str() : "");
  });
}};

}  // namespace
