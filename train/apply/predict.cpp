// Applying trained models to new frames (train/apply/predict.h).
#include "train/apply/predict.h"

#include <unistd.h>

#include <opencv2/imgproc.hpp>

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
#include <optional>
#include <stdexcept>
#include <thread>

#include "data/calib.h"
#include "data/kitti.h"
#include "data/lidar_images.h"
#include "data/modality.h"
#include "data/network_input.h"
#include "data/npy.h"
#include "eval/bev.h"
#include "eval/frame_truth.h"
#include "eval/metrics.h"
#include "eval/pictures.h"
#include "fusion/output_check.h"
#include "nn/autograd.h"
#include "nn/threads.h"
#include "train/apply/ensemble.h"
#include "train/core/outputs.h"

namespace roadfuse::train {
namespace fs = std::filesystem;
namespace {

// A model with what it reads frames with.
struct Member {
  LoadedModel loaded;
  data::FrameSource source;
  data::LidarImageOptions lidar;  // data::lidar_image_options of the config
  std::string lidar_key;          // data::lidar_images_key of `lidar`: members with the same key share a read
};

std::vector<Member> load_members(const std::vector<ModelSpec>& models, const PredictOptions& options) {
  std::vector<Member> members;
  for (const ModelSpec& spec : models) {
    Member m;
    m.loaded = load_model(spec, options.overrides);
    m.source = data::kitti_frame_source(m.loaded.run.data, options.kitti, options.split);
    m.lidar = data::lidar_image_options(m.loaded.run.data);
    m.lidar_key = data::lidar_images_key(m.lidar);
    members.push_back(std::move(m));
  }
  return members;
}

}  // namespace

int stored_threshold(const std::string& checkpoint, const std::string& view) {
  const fs::path metrics = fs::path(checkpoint).parent_path() / "metrics.json";
  auto missing = [&](const std::string& why) {
    return std::runtime_error(checkpoint + ": " + why + "; vote and confidence need each member's threshold: "
                              "give them with --thresholds K1,K2,... (bytes 0..255)");
  };
  if (!fs::exists(metrics)) throw missing("no metrics.json beside it to take its MaxF threshold from");
  std::ifstream in(metrics);
  try {
    const nlohmann::json j = nlohmann::json::parse(in);
    return j.at("test").at(view).at("all").at("threshold_byte").get<int>();
  } catch (const nlohmann::json::exception&) {
    throw missing(metrics.string() + " holds no test." + view + ".all.threshold_byte");
  }
}

PredictSummary run_predict(const std::vector<ModelSpec>& models, const PredictOptions& options) {
  if (models.empty()) throw std::runtime_error("predict: no model to apply");
  std::vector<Member> members = load_members(models, options);
  const std::size_t n = members.size();
  std::vector<std::string> roots = {options.kitti};
  for (const Member& m : members) roots.push_back(m.loaded.run.data.root);
  if (options.save_arrays && n > 1)
    throw std::runtime_error("--save-arrays: writes one model's input and output; give one checkpoint, not " +
                             std::to_string(n));
  eval::MergeOptions merge = options.merge;
  eval::MergeOptions bev_merge = merge;
  if (n > 1) {
    if (merge.method == eval::MergeMethod::Weighted && merge.weights.empty()) {
      std::vector<const LoadedModel*> loaded;
      for (const Member& m : members) loaded.push_back(&m.loaded);
      merge.weights = validation_weights(loaded);
    }
    if (eval::merge_uses_thresholds(merge.method) && merge.thresholds.empty()) {
      for (const Member& m : members) {
        merge.thresholds.push_back(stored_threshold(m.loaded.spec.checkpoint, "perspective"));
        if (options.bev) bev_merge.thresholds.push_back(stored_threshold(m.loaded.spec.checkpoint, "bev"));
      }
    } else {
      bev_merge.thresholds = merge.thresholds;
    }
    bev_merge.weights = merge.weights;
    eval::check_merge_options(merge, n);
    if (options.bev) eval::check_merge_options(bev_merge, n);
  }
  const data::KittiLayout layout(options.kitti, options.split);
  const bool terminal = isatty(STDERR_FILENO) != 0;
  // The LiDAR maps any member reads (a frame is read once per distinct data.lidar).
  std::vector<std::string> lidar_inputs;
  for (const Member& m : members)
    for (const std::string& in : m.loaded.run.data.inputs) lidar_inputs.push_back(in);
  const std::vector<std::string> ids = members.front().source.list_ids();
  if (ids.empty()) throw std::runtime_error(options.kitti + "/" + options.split + "/image_2: no frames");
  claim_output_folder(options.out, "--out", "predict", roots, options.force);
  fs::create_directories(options.out + "/overlay");
  if (options.bev) fs::create_directories(options.out + "/bev");
  if (options.save_arrays) fs::create_directories(options.out + "/arrays");
  using clock = std::chrono::steady_clock;
  auto seconds_since = [](clock::time_point t) { return std::chrono::duration<double>(clock::now() - t).count(); };
  const std::size_t frame_count = ids.size();
  std::vector<double> t_read(frame_count), t_lidar(frame_count), t_network(frame_count), t_write(frame_count);
  // parallel_frames: each worker takes whole frames with its own copy of the models and the
  // network on one core, so no stage waits on another and no parallel region is shared (the most
  // frames/s; bench_infer's frames_in_parallel measures it). Otherwise one frame at a time with
  // the network on every thread: the lowest latency per frame.
  const int threads = nn::num_threads();
  const int workers = options.parallel_frames ? static_cast<int>(std::min<std::size_t>(threads, frame_count)) : 1;
  std::vector<std::vector<Member>> crews;
  crews.push_back(std::move(members));
  for (int w = 1; w < workers; ++w) crews.push_back(load_members(models, options));
  std::mutex progress_mutex;
  std::size_t done = 0;
  // Models trained in bird's-eye view (data.view "bev") predict the devkit's grid: their BEV
  // image is their output, and their perspective one the way back (data/bev.h to_perspective).
  bool any_bev_model = false;
  for (const Member& m : crews.front()) any_bev_model |= m.loaded.run.data.view == "bev";
  auto process = [&](std::size_t i, std::vector<Member>& crew) {
    std::vector<cv::Mat> maps, bev_native;  // bev_native: a BEV model's own BEV bytes, else empty
    cv::Mat rgb;
    if (any_bev_model) rgb = data::read_image(layout.image_path(ids[i]));
    std::optional<eval::BevTransform> bev_transform;
    auto transform = [&]() -> const eval::BevTransform& {
      if (!bev_transform)
        bev_transform.emplace(data::read_calib(layout.calib_path(ids[i])), rgb.cols, rgb.rows,
                              layout.calib_path(ids[i]));
      return *bev_transform;
    };
    double read = 0, lidar = 0, network = 0;
    // Members with the same LiDAR options share one read of the frame.
    std::map<std::string, data::Frame> frames;
    for (Member& m : crew) {
      const data::DataOptions& dc = m.loaded.run.data;
      const std::string& key = m.lidar_key;
      if (!frames.count(key)) {
        data::LoadTiming timing;
        data::LoadOptions load;
        load.ground_truth = false;  // predictions need none
        load.maps = data::LidarMaps::for_inputs(lidar_inputs);
        load.timing = &timing;
        data::Frame f = data::load_frame(options.kitti, options.split, ids[i], m.lidar, load);
        if (options.strict && data::uses_lidar(dc.inputs) && !f.lidar_warning.empty())
          throw std::runtime_error(f.lidar_warning + " (an error with --strict)");
        read += timing.read;
        lidar += timing.lidar;
        frames.emplace(key, std::move(f));
      }
      const data::Frame& frame = frames.at(key);
      const auto t_net = clock::now();
      const bool bev_model = dc.view == "bev";
      if (rgb.empty()) rgb = frame.rgb;
      const std::vector<float> planes = data::network_input(frame, dc, m.source);
      const int64_t h = dc.height, w = dc.width;
      const nn::Tensor x = nn::Tensor::from_vector({1, m.loaded.model->input_channels(), h, w}, planes);
      {
        nn::NoGradGuard no_grad;
        const nn::Tensor logits = m.loaded.model->forward(x);
        fusion::check_frame_logits(*m.loaded.model, x, logits, {ids[i]});
        const nn::Tensor p = nn::sigmoid(logits);
        if (options.save_arrays) {
          data::write_npy(options.out + "/arrays/" + ids[i] + "_input.npy", x.shape(), x.data());
          data::write_npy(options.out + "/arrays/" + ids[i] + "_probability.npy", {h, w}, p.data());
        }
        const cv::Mat probability(static_cast<int>(h), static_cast<int>(w), CV_32F, const_cast<float*>(p.data()));
        if (bev_model) {
          const eval::BevTransform& bev = transform();
          bev_native.push_back(eval::devkit_bytes(probability, cv::Size(bev.cols(), bev.rows()), ids[i]));
          maps.push_back(bev.to_perspective(bev_native.back(), ids[i]));
        } else {
          bev_native.emplace_back();
          maps.push_back(eval::devkit_bytes(probability, frame.rgb.size(), ids[i]));
        }
      }
      network += seconds_since(t_net);
    }
    // One member is written as it is (its bytes), several merged.
    const auto t_merge = clock::now();
    const cv::Mat bytes = n == 1 ? maps.front() : eval::quantise_probability(eval::merge_maps(maps, merge, ids[i]), ids[i]);
    network += seconds_since(t_merge);
    const auto t_out = clock::now();
    const std::string name = data::road_result_name(ids[i]);
    eval::write_png_atomic(options.out + "/" + name + ".png", bytes);
    if (options.bev) {
      const eval::BevTransform& bev = transform();
      std::vector<cv::Mat> bev_maps;
      for (std::size_t k = 0; k < maps.size(); ++k)
        bev_maps.push_back(bev_native[k].empty() ? bev.to_bev(maps[k], ids[i]) : bev_native[k]);
      const cv::Mat bev_bytes =
          n == 1 ? bev_maps.front()
                 : eval::quantise_probability(eval::merge_maps(bev_maps, bev_merge, ids[i] + " (BEV)"), ids[i]);
      eval::write_png_atomic(options.out + "/bev/" + name + ".png", bev_bytes);
    }
    cv::Mat overlay = rgb.clone();
    cv::Mat green(overlay.size(), CV_8UC3, cv::Scalar(0, 255, 0)), blended;
    cv::addWeighted(rgb, 0.5, green, 0.5, 0.0, blended);
    blended.copyTo(overlay, bytes >= 128);
    eval::write_png_atomic(options.out + "/overlay/" + ids[i] + ".png", overlay);
    t_read[i] = read;
    t_lidar[i] = lidar;
    t_network[i] = network;
    t_write[i] = seconds_since(t_out);
    const std::lock_guard<std::mutex> lock(progress_mutex);
    // On a terminal one line redrawn; in a log file one plain line per frame.
    std::fprintf(stderr, terminal ? "\rpredict: %zu/%zu %s" : "predict: %zu/%zu %s\n", ++done, frame_count,
                 ids[i].c_str());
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
        if (terminal) std::fprintf(stderr, "\n");
        throw std::runtime_error(e);
      }
  }
  PredictSummary summary;
  summary.wall_seconds = seconds_since(start);
  summary.frames = frame_count;
  summary.models = n;
  summary.workers = workers;
  summary.threads = workers > 1 ? 1 : threads;
  summary.read = std::move(t_read);
  summary.lidar = std::move(t_lidar);
  summary.network = std::move(t_network);
  summary.write = std::move(t_write);
  if (terminal) std::fprintf(stderr, "\n");
  return summary;
}

}  // namespace roadfuse::train
