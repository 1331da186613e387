// `roadfuse score`: scores any method's probability PNGs like the KITTI devkit (eval/score.h).
#include <cstdio>
#include <iostream>
#include <memory>

#include "eval/score.h"
#include "nn/atomic_file.h"
#include "train/cli/cli.h"
#include "train/cli/options.h"
#include "train/core/outputs.h"

namespace {

struct ScoreArgs {
  roadfuse::eval::ScoreOptions options;
  std::string out;
  bool force = false;
};

// What `score --out` writes: a JSON object with the scored frames and a view's metrics.
bool is_score_json(const std::string& path) {
  try {
    const nlohmann::json j = nlohmann::json::parse(roadfuse::nn::read_file(path));
    return j.is_object() && j.contains("frames") && (j.contains("perspective") || j.contains("bev"));
  } catch (const std::exception&) {
    return false;
  }
}

const roadfuse::cli::Registrar reg{"score", 80, roadfuse::cli::Mpi::one_process, [](CLI::App& app) {
  auto args = std::make_shared<ScoreArgs>();
  auto* cmd = app.add_subcommand(
      "score",
      "Score a folder of probability PNGs from any method against KITTI road ground truth,\n"
      "exactly as the devkit's evaluateRoad.py: PNGs named <cat>_road_<NNNNNN>.png, one per file\n"
      "in KITTI/training/gt_image_2, pooled per category (um, umm, uu) and overall; MaxF, AP,\n"
      "PRE, REC, FPR, FNR and IoU at the MaxF threshold. --bev scores in the bird's-eye view the\n"
      "KITTI server uses (needs Tr_cam_to_road in training/calib).\n"
      "Accepted predictions: one grey channel, 8-bit (probability = value/255, as the devkit) or\n"
      "16-bit (probability = value/65535; a 16-bit file holding only 0..255 is an error). Colour,\n"
      "grey+alpha and float images are errors naming the file and its type.\n"
      "Example: roadfuse score --pred runs/early_rgb_adi/kitti --kitti /data/kitti_road --bev "
      "--out scores.json");
  cmd->add_option("--pred", args->options.pred_dir, "Folder of <cat>_road_<NNNNNN>.png probability maps")
      ->required();
  cmd->add_option("--kitti", args->options.kitti_dir, "KITTI road root holding training/gt_image_2")
      ->required();
  cmd->add_option("--target", args->options.target,
                  "road (default: <cat>_road_* of every category) or lane (the ego-lane: um_lane_* of the "
                  "um frames, category um_lane, the server's UM_LANE)")
      ->check(CLI::IsMember({"road", "lane"}));
  cmd->add_flag("--bev", args->options.bev, "Also score in bird's-eye view");
  cmd->add_flag("--bev-pred", args->options.pred_in_bev,
                "The predictions are BEV images (400x800, as `predict --bev` writes for the KITTI "
                "server): score them in bird's-eye view only");
  cmd->add_option("--out", args->out, "Write the metrics as JSON to this file");
  roadfuse::cli::add_force_flag(cmd, args->force, "--out");
  cmd->callback([args] {
    if (args->options.pred_in_bev && args->options.bev)
      throw std::runtime_error("score: --bev-pred scores BEV predictions; --bev transforms perspective ones (give one)");
    if (!args->out.empty())
      roadfuse::train::check_output_file(args->out, "--out", "a score JSON written by roadfuse score", is_score_json,
                                         {args->options.kitti_dir}, args->force);
    const auto result = roadfuse::eval::score_directory(args->options);
    std::printf("score: %zu frames from %s\n", result.frame_ids.size(), args->options.pred_dir.c_str());
    if (!args->options.pred_in_bev)
      std::printf("\nperspective view\n%s", roadfuse::eval::metrics_table(result.perspective).c_str());
    if (args->options.bev || args->options.pred_in_bev)
      std::printf("\nbird's-eye view\n%s", roadfuse::eval::metrics_table(result.bev).c_str());
    if (!args->out.empty()) {
      roadfuse::nn::write_file_atomic(args->out, roadfuse::eval::score_json(result).dump(2) + "\n");
      std::printf("\nwrote %s\n", args->out.c_str());
    }
  });
}};

}  // namespace
