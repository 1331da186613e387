// `roadfuse predict`: applies a checkpoint to the frames of a KITTI layout folder and writes
// devkit-style probability PNGs plus overlays.
#include <opencv2/imgproc.hpp>

#include <cstdio>
#include <filesystem>
#include <memory>

#include "data/cache.h"
#include "data/kitti.h"
#include "eval/metrics.h"
#include "eval/pictures.h"
#include "train/config.h"
#include "nn/autograd.h"
#include "train/checkpoint_io.h"
#include "train/cli.h"

namespace {

struct PredictArgs {
  std::string checkpoint, kitti, split = "testing", out;
  bool strict = false;
};

// "um_000012" -> "um_road_000012", the devkit's name for a road result of that frame.
std::string devkit_name(const std::string& id) {
  const auto cut = id.find('_');
  return id.substr(0, cut) + "_road" + id.substr(cut);
}

const roadfuse::cli::Registrar reg{"predict", 51, [](CLI::App& app) {
  auto a = std::make_shared<PredictArgs>();
  auto* cmd = app.add_subcommand(
      "predict",
      "Apply a checkpoint to every frame of DIR/<split> (image_2, calib, velodyne): writes an\n"
      "8-bit road probability PNG per frame, named as the KITTI devkit and server expect\n"
      "(<out>/um_road_000000.png), and an overlay (<out>/overlay/<id>.png, road >= 0.5 in green).\n"
      "`roadfuse score --pred <out> --kitti DIR` then scores them where ground truth exists.\n"
      "Example: roadfuse predict runs/demo_cv/fold_0/best.safetensors --kitti datasets/synth "
      "--split training --out runs/pred");
  cmd->add_option("checkpoint", a->checkpoint, "Model checkpoint (.safetensors)")->required();
  cmd->add_option("--kitti", a->kitti, "KITTI road layout folder")->required();
  cmd->add_option("--split", a->split, "training or testing (default testing)")
      ->check(CLI::IsMember({"training", "testing"}));
  cmd->add_option("--out", a->out, "Output folder")->required();
  roadfuse::cli::add_strict_flag(cmd, a->strict);
  cmd->callback([a] {
    using namespace roadfuse;
    train::RunConfig config = train::run_config(train::checkpoint_config(a->checkpoint),
                                                a->checkpoint + " (stored config)");
    config.data.strict = a->strict;
    fusion::FusionModel model(config.model);
    train::load_run_checkpoint(a->checkpoint, model, nullptr, config.json);
    model.eval();
    const data::DataOptions& dc = config.data;
    const data::FrameSource source = data::kitti_frame_source(dc, a->kitti, a->split);
    const std::vector<std::string> ids = source.list_ids();
    if (ids.empty()) throw std::runtime_error(a->kitti + "/" + a->split + "/image_2: no frames");
    std::filesystem::create_directories(a->out + "/overlay");
    const int64_t h = dc.height, w = dc.width;
    for (std::size_t i = 0; i < ids.size(); ++i) {
      const data::Frame frame = source.load(ids[i]);
      const std::vector<float> planes = data::network_input(frame, dc, source);
      const nn::Tensor x = nn::Tensor::from_vector({1, model.input_channels(), h, w}, planes);
      cv::Mat prob;
      {
        nn::NoGradGuard no_grad;
        const nn::Tensor p = nn::sigmoid(model.forward(x));
        cv::resize(cv::Mat(static_cast<int>(h), static_cast<int>(w), CV_32F,
                           const_cast<float*>(p.data())),
                   prob, frame.rgb.size(), 0, 0, cv::INTER_LINEAR);
      }
      const cv::Mat bytes = eval::quantise_probability(cv::min(cv::max(prob, 0.0), 1.0), ids[i]);
      eval::write_png_atomic(a->out + "/" + devkit_name(ids[i]) + ".png", bytes);
      cv::Mat overlay = frame.rgb.clone();
      cv::Mat green(overlay.size(), CV_8UC3, cv::Scalar(0, 255, 0)), blended;
      cv::addWeighted(frame.rgb, 0.5, green, 0.5, 0.0, blended);
      blended.copyTo(overlay, bytes >= 128);
      eval::write_png_atomic(a->out + "/overlay/" + ids[i] + ".png", overlay);
      std::fprintf(stderr, "\rpredict: %zu/%zu %s", i + 1, ids.size(), ids[i].c_str());
    }
    std::fprintf(stderr, "\n");
    std::printf("predict: wrote %zu probability PNGs to %s\n", ids.size(), a->out.c_str());
  });
}};

}  // namespace
