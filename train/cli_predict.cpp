// `roadfuse predict`: applies one checkpoint, or several merged into one map (eval/ensemble.h),
// to the frames of a KITTI layout folder and writes devkit-style probability PNGs plus overlays,
// and with --bev the bird's-eye-view images the KITTI server scores.
#include <opencv2/imgproc.hpp>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <thread>

#include "data/cache.h"
#include "data/calib.h"
#include "data/kitti.h"
#include "data/lidar_images.h"
#include "data/modality.h"
#include "data/npy.h"
#include "eval/bev.h"
#include "eval/ensemble.h"
#include "eval/metrics.h"
#include "eval/pictures.h"
#include "nn/autograd.h"
#include "nn/threads.h"
#include "train/checkpoint_io.h"
#include "train/cli.h"
#include "train/config.h"
#include "train/ensemble.h"

namespace {

namespace fs = std::filesystem;

struct PredictArgs {
  std::vector<std::string> checkpoints;
  std::string run;
  int fold = 0;
  std::string kitti, split = "testing", out;
  std::string method = "mean";
  std::string weights, thresholds;
  int kernel_size = 5;
  double alpha = 0.1;
  bool bev = false;
  bool strict = false;
  bool save_arrays = false;
  std::string parallel = "frames";
};

struct Member {
  std::string checkpoint;
  roadfuse::train::RunConfig config;
  std::unique_ptr<roadfuse::fusion::FusionModel> model;
  roadfuse::data::FrameSource source;
  roadfuse::data::LidarImageOptions lidar;  // data::lidar_image_options of the config
  std::string lidar_key;                    // data::lidar_images_key of `lidar`
  double val_maxf = -1;
};

// The MaxF threshold byte (perspective, or BEV) of the test scores `train`/`cv` wrote beside a
// checkpoint (metrics.json), for vote and confidence without --thresholds.
int stored_threshold(const std::string& checkpoint, const char* view) {
  const fs::path metrics = fs::path(checkpoint).parent_path() / "metrics.json";
  auto missing = [&](const std::string& why) {
    return std::runtime_error(checkpoint + ": " + why + "; vote and confidence need each member's threshold: "
                              "give them with --thresholds K1,K2,... (bytes 0..255)");
  };
  if (!fs::exists(metrics)) throw missing("no metrics.json beside it to take its MaxF threshold from");
  std::ifstream in(metrics);
  nlohmann::json j;
  try {
    in >> j;
    return j.at("test").at(view).at("all").at("threshold_byte").get<int>();
  } catch (const nlohmann::json::exception&) {
    throw missing(metrics.string() + " holds no test." + view + ".all.threshold_byte");
  }
}

const roadfuse::cli::Registrar reg{"predict", 51, [](CLI::App& app) {
  auto a = std::make_shared<PredictArgs>();
  auto* cmd = app.add_subcommand(
      "predict",
      "Apply a checkpoint, or several merged into one map, to every frame of DIR/<split>\n"
      "(image_2, calib, velodyne): writes an 8-bit road probability PNG per frame, named as the\n"
      "KITTI devkit and server expect (<out>/um_road_000000.png), and an overlay\n"
      "(<out>/overlay/<id>.png, road >= 0.5 in green). With --bev also <out>/bev/um_road_000000.png,\n"
      "the KITTI server's bird's-eye view (the devkit's transform, as `score --bev`; for a\n"
      "submission, zip the files of <out>/bev/). Several checkpoints (or --run) are merged with\n"
      "--method as in `roadfuse ensemble` (in BEV after the transform).\n"
      "`roadfuse score --pred <out> --kitti DIR` then scores them where ground truth exists.\n"
      "Example: roadfuse predict --run runs/demo_cv --kitti data_road --split testing --bev --out runs/sub");
  cmd->add_option("checkpoint", a->checkpoints, "Model checkpoints (.safetensors)");
  cmd->add_option("--run", a->run, "A cv run (every fold), a train run, or an ablate run (every model at --fold)");
  cmd->add_option("--fold", a->fold, "With an ablate --run: the fold of each model (default 0)");
  cmd->add_option("--kitti", a->kitti, "KITTI road layout folder")->required();
  cmd->add_option("--split", a->split, "training or testing (default testing)")
      ->check(CLI::IsMember({"training", "testing"}));
  cmd->add_option("--out", a->out, "Output folder")->required();
  cmd->add_option("--method", a->method, "Several members: mean (default), weighted, max, logit_mean, vote, confidence");
  cmd->add_option("--weights", a->weights, "weighted: W1,W2,... (default: each member's validation MaxF)");
  cmd->add_option("--thresholds", a->thresholds,
                  "vote, confidence: each member's road threshold byte K1,K2,... (default: its test MaxF "
                  "threshold from the metrics.json beside it)");
  cmd->add_option("--kernel-size", a->kernel_size, "confidence: the box filter's size, odd (default 5)");
  cmd->add_option("--alpha", a->alpha, "confidence: L_C = ceil(k/2)/k - alpha (default 0.1)");
  cmd->add_flag("--bev", a->bev, "Also write the bird's-eye-view images (<out>/bev/) the KITTI server scores");
  cmd->add_flag("--save-arrays", a->save_arrays,
                "One checkpoint: also write <out>/arrays/<id>_input.npy (the network input [1, C, h, w],\n"
                "data.inputs in order) and <id>_probability.npy (sigmoid of the logits, [h, w] at the\n"
                "model's size, before the resize to the frame), to check another runtime against roadfuse");
  cmd->add_option("--parallel", a->parallel,
                  "With several --threads: frames (default) runs that many frames at once, each on one\n"
                  "core with its own copy of the models (the most frames/s; the same bytes as --threads 1);\n"
                  "network runs one frame at a time with the network on every thread (the lowest latency)")
      ->check(CLI::IsMember({"frames", "network"}));
  roadfuse::cli::add_strict_flag(cmd, a->strict);
  cmd->callback([a] {
    using namespace roadfuse;
    if (a->checkpoints.empty() == a->run.empty())
      throw std::runtime_error("predict: give either checkpoints or --run (one of them)");
    std::vector<std::string> paths = a->checkpoints;
    if (!a->run.empty())
      for (const auto& m : train::ensemble_members_of_run(a->run, a->fold)) paths.push_back(m.checkpoint);
    eval::MergeOptions merge;
    merge.method = eval::parse_merge_method(a->method, "--method");
    merge.kernel_size = a->kernel_size;
    merge.alpha = a->alpha;
    auto load_members = [&] {
      std::vector<Member> loaded_members;
      for (const std::string& path : paths) {
        Member m;
        m.checkpoint = path;
        train::CheckpointModel loaded = train::load_checkpoint_model(path);
        m.config = std::move(loaded.run);
        m.config.data.strict = a->strict;
        m.model = std::move(loaded.model);
        m.val_maxf = loaded.state.best_val_maxf;
        m.model->eval();
        m.source = data::kitti_frame_source(m.config.data, a->kitti, a->split);
        m.lidar = data::lidar_image_options(m.config.data);
        m.lidar_key = data::lidar_images_key(m.lidar);
        loaded_members.push_back(std::move(m));
      }
      return loaded_members;
    };
    std::vector<Member> members = load_members();
    const std::size_t n = members.size();
    if (a->save_arrays && n > 1)
      throw std::runtime_error("--save-arrays: writes one model's input and output; give one checkpoint, not " +
                               std::to_string(n));
    eval::MergeOptions bev_merge = merge;
    if (n > 1) {
      if (!a->weights.empty()) {
        if (merge.method != eval::MergeMethod::Weighted)
          throw std::runtime_error("--weights: only --method weighted reads weights");
        merge.weights = roadfuse::cli::parse_number_list(a->weights, "--weights");
      } else if (merge.method == eval::MergeMethod::Weighted) {
        std::vector<std::string> checkpoints;
        std::vector<double> val_maxf;
        for (const Member& m : members) {
          checkpoints.push_back(m.checkpoint);
          val_maxf.push_back(m.val_maxf);
        }
        merge.weights = train::validation_weights(checkpoints, val_maxf);
      }
      if (eval::merge_uses_thresholds(merge.method)) {
        if (!a->thresholds.empty()) {
          for (double t : roadfuse::cli::parse_number_list(a->thresholds, "--thresholds")) {
            if (t != std::floor(t) || t < 0 || t > 255)
              throw std::runtime_error("--thresholds: " + std::to_string(t) + " is not a byte 0..255");
            merge.thresholds.push_back(static_cast<int>(t));
          }
          bev_merge.thresholds = merge.thresholds;
        } else {
          for (const Member& m : members) {
            merge.thresholds.push_back(stored_threshold(m.checkpoint, "perspective"));
            if (a->bev) bev_merge.thresholds.push_back(stored_threshold(m.checkpoint, "bev"));
          }
        }
      }
      bev_merge.weights = merge.weights;
      eval::check_merge_options(merge, n);
      if (a->bev) eval::check_merge_options(bev_merge, n);
    }
    const data::KittiLayout layout(a->kitti, a->split);
    // The LiDAR maps any member reads (a frame is read once per distinct data.lidar).
    std::vector<std::string> lidar_inputs;
    for (const Member& m : members)
      for (const std::string& in : m.config.data.inputs) lidar_inputs.push_back(in);
    const std::vector<std::string> ids = members.front().source.list_ids();
    if (ids.empty()) throw std::runtime_error(a->kitti + "/" + a->split + "/image_2: no frames");
    fs::create_directories(a->out + "/overlay");
    if (a->bev) fs::create_directories(a->out + "/bev");
    if (a->save_arrays) fs::create_directories(a->out + "/arrays");
    using clock = std::chrono::steady_clock;
    auto seconds_since = [](clock::time_point t) { return std::chrono::duration<double>(clock::now() - t).count(); };
    const std::size_t frame_count = ids.size();
    std::vector<double> t_read(frame_count), t_lidar(frame_count), t_network(frame_count), t_write(frame_count);
    // --parallel frames (the default): with several threads, each worker takes whole frames, with
    // its own copy of the models and the network on one core. No stage then waits on another and
    // no parallel region is shared: on 2 cores that gave 1.6-1.85x the frames/s of running the
    // network on both (README; bench_infer's frames_in_parallel, bench/README.md, 1.2-1.6x);
    // every frame's bytes are those of --threads 1. --parallel network runs one frame at a time, the network on every thread: the
    // lower latency per frame.
    const int threads = nn::num_threads();
    const int workers = a->parallel == "frames" ? static_cast<int>(std::min<std::size_t>(threads, frame_count)) : 1;
    std::vector<std::vector<Member>> crews;
    crews.push_back(std::move(members));
    for (int w = 1; w < workers; ++w) crews.push_back(load_members());
    std::mutex progress_mutex;
    std::size_t done = 0;
    const bool tty = ::isatty(STDERR_FILENO) == 1;  // as train's progress (train/progress.h)
    clock::time_point last_line = clock::now();
    auto process = [&](std::size_t i, std::vector<Member>& crew) {
      std::vector<cv::Mat> maps;
      cv::Mat rgb;
      double read = 0, lidar = 0, network = 0;
      // Members with the same LiDAR options share one read of the frame.
      std::map<std::string, data::Frame> frames;
      for (Member& m : crew) {
        const data::DataOptions& dc = m.config.data;
        const std::string& key = m.lidar_key;
        if (!frames.count(key)) {
          data::LoadTiming timing;
          data::LoadOptions load;
          load.ground_truth = false;  // predictions need none
          load.maps = data::LidarMaps::for_inputs(lidar_inputs);
          load.timing = &timing;
          data::Frame f = data::load_frame(a->kitti, a->split, ids[i], m.lidar, load);
          if (dc.strict && data::uses_lidar(dc.inputs) && !f.lidar_warning.empty())
            throw std::runtime_error(f.lidar_warning + " (an error with --strict)");
          read += timing.read;
          lidar += timing.lidar;
          frames.emplace(key, std::move(f));
        }
        const data::Frame& frame = frames.at(key);
        const auto t_net = clock::now();
        if (rgb.empty()) rgb = frame.rgb;
        const std::vector<float> planes = data::network_input(frame, dc, m.source);
        const int64_t h = dc.height, w = dc.width;
        const nn::Tensor x = nn::Tensor::from_vector({1, m.model->input_channels(), h, w}, planes);
        cv::Mat prob;
        {
          nn::NoGradGuard no_grad;
          const nn::Tensor p = nn::sigmoid(m.model->forward(x));
          if (a->save_arrays) {
            data::write_npy(a->out + "/arrays/" + ids[i] + "_input.npy", x.shape(), x.data());
            data::write_npy(a->out + "/arrays/" + ids[i] + "_probability.npy", {h, w}, p.data());
          }
          cv::resize(cv::Mat(static_cast<int>(h), static_cast<int>(w), CV_32F, const_cast<float*>(p.data())),
                     prob, frame.rgb.size(), 0, 0, cv::INTER_LINEAR);
        }
        maps.push_back(eval::quantise_probability(cv::min(cv::max(prob, 0.0), 1.0), ids[i]));
        network += seconds_since(t_net);
      }
      // One member is written as it is (its bytes), several merged.
      const auto t_merge = clock::now();
      const cv::Mat bytes = n == 1 ? maps.front() : eval::quantise_probability(eval::merge_maps(maps, merge, ids[i]), ids[i]);
      network += seconds_since(t_merge);
      const auto t_out = clock::now();
      const std::string name = data::road_result_name(ids[i]);
      eval::write_png_atomic(a->out + "/" + name + ".png", bytes);
      if (a->bev) {
        const eval::BevTransform bev(data::read_calib(layout.calib_path(ids[i])), bytes.cols, bytes.rows,
                                     layout.calib_path(ids[i]));
        std::vector<cv::Mat> bev_maps;
        for (const cv::Mat& m : maps) bev_maps.push_back(bev.to_bev(m, ids[i]));
        const cv::Mat bev_bytes =
            n == 1 ? bev_maps.front()
                   : eval::quantise_probability(eval::merge_maps(bev_maps, bev_merge, ids[i] + " (BEV)"), ids[i]);
        eval::write_png_atomic(a->out + "/bev/" + name + ".png", bev_bytes);
      }
      cv::Mat overlay = rgb.clone();
      cv::Mat green(overlay.size(), CV_8UC3, cv::Scalar(0, 255, 0)), blended;
      cv::addWeighted(rgb, 0.5, green, 0.5, 0.0, blended);
      blended.copyTo(overlay, bytes >= 128);
      eval::write_png_atomic(a->out + "/overlay/" + ids[i] + ".png", overlay);
      t_read[i] = read;
      t_lidar[i] = lidar;
      t_network[i] = network;
      t_write[i] = seconds_since(t_out);
      const std::lock_guard<std::mutex> lock(progress_mutex);
      ++done;
      // A redrawn line on a terminal; in a log, a plain line every few seconds and the last one.
      if (tty) {
        std::fprintf(stderr, "\rpredict: %zu/%zu %s", done, frame_count, ids[i].c_str());
      } else if (done == frame_count || seconds_since(last_line) >= 5.0) {
        std::fprintf(stderr, "predict: %zu/%zu %s\n", done, frame_count, ids[i].c_str());
        last_line = clock::now();
      }
    };
    const auto start = clock::now();
    if (workers == 1) {
      for (std::size_t i = 0; i < frame_count; ++i) process(i, crews.front());
    } else {
      // One thread per worker; the engine's threads are 1 inside (restored after, errors too).
      struct ThreadCount {
        int saved = nn::num_threads();
        ~ThreadCount() { nn::set_num_threads(saved); }
      } restore;
      nn::set_num_threads(1);
      std::atomic<std::size_t> next{0};
      std::atomic<bool> failed{false};
      std::vector<std::string> errors(frame_count);  // the first by frame order is rethrown
      std::vector<std::thread> pool;
      for (int w = 0; w < workers; ++w)
        pool.emplace_back([&, w] {
          for (std::size_t i = next++; i < frame_count && !failed; i = next++) {
            try {
              process(i, crews[static_cast<std::size_t>(w)]);
            } catch (const std::exception& e) {
              errors[i] = e.what();
              failed = true;
            }
          }
        });
      for (std::thread& t : pool) t.join();
      for (const std::string& e : errors)
        if (!e.empty()) {
          if (tty) std::fprintf(stderr, "\n");
          throw std::runtime_error(e);
        }
    }
    const double wall = seconds_since(start);
    if (tty) std::fprintf(stderr, "\n");
    // Per-frame latency by stage (each frame's own, whether frames ran in parallel or not).
    auto quantile = [](std::vector<double> v, double q) {
      std::sort(v.begin(), v.end());
      return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5)];
    };
    std::vector<double> total(frame_count);
    for (std::size_t i = 0; i < frame_count; ++i) total[i] = t_read[i] + t_lidar[i] + t_network[i] + t_write[i];
    const std::string how = workers > 1 ? std::to_string(workers) + " frames in parallel, 1 thread each"
                                        : std::to_string(threads) + " thread(s), one frame at a time";
    std::printf("predict: latency per frame in ms, median / p95 (%s): read %.1f / %.1f, LiDAR images "
                "%.1f / %.1f, network %.1f / %.1f, write %.1f / %.1f, total %.1f / %.1f; %.1f frames/s\n",
                how.c_str(), 1e3 * quantile(t_read, 0.5), 1e3 * quantile(t_read, 0.95),
                1e3 * quantile(t_lidar, 0.5), 1e3 * quantile(t_lidar, 0.95), 1e3 * quantile(t_network, 0.5),
                1e3 * quantile(t_network, 0.95), 1e3 * quantile(t_write, 0.5), 1e3 * quantile(t_write, 0.95),
                1e3 * quantile(total, 0.5), 1e3 * quantile(total, 0.95), static_cast<double>(ids.size()) / wall);
    std::printf("predict: wrote %zu probability PNGs%s to %s%s\n", ids.size(), a->bev ? " and BEV images" : "",
                a->out.c_str(), n > 1 ? (" (" + std::to_string(n) + " members, " + a->method + ")").c_str() : "");
  });
}};

}  // namespace
