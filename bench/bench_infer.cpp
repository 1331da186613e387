// bench_infer: end-to-end inference on full 1242x375 KITTI frames, as JSON lines.
//
// A frame goes through: read (image, calib, point cloud), LiDAR images (projection, ALT/ADI at
// full resolution, or on the network's grid with data.lidar.resolution "network"; both are
// measured, side by side, unless --lidar-resolution says otherwise), network input (resize,
// normalise), network (forward + sigmoid), threshold
// (probability >= 0.5 at full resolution). The models are the thesis U-Net (no batch norm) with
// RGB + ADI, early / late / cross fusion, at the training resolution 128x416, random weights
// (the time does not depend on them).
// Two modes:
// - sequential: one frame after another; the per-stage medians and p95 come from here.
// - pipelined: a loader thread reads frame i+1 and makes its LiDAR images and network input
//   while the network runs on frame i (a queue of two frames), so the throughput is set by the
//   slower stage, not by the sum of the stages.
// - frames_in_parallel (threads > 1): one worker per thread, each taking whole frames (read to
//   threshold) on one core with its own copy of the model: no stage waits on another and no
//   parallel region is shared, at the price of a frame's latency being its one-core time.
// Frames: the real um_000000 of tests/data/kitti and 8 synthetic frames written to a temp
// folder, cycled for --frames frames (after 3 warm-up frames).
//   bench_infer [--threads 1,2] [--models early16,...] [--frames N] [--kitti DIR]
//               [--lidar-resolution image,network] [--precision fp32,bf16]
// --precision: the convs' arithmetic (train.precision, nn/precision.h), default fp32; bf16 needs a
// CPU and build with AVX-512 BF16.
// One line per (model, threads, mode); the last line {"bench":"infer_summary",...} holds the
// bar of bench/README.md: early16 at 2 threads, the faster of the two overlapped modes, frames/s.
#include <opencv2/imgproc.hpp>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <memory>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <map>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "data/network_input.h"
#include "data/kitti.h"
#include "data/lidar_images.h"
#include "data/synth.h"
#include "fusion/model.h"
#include "nn/allocator.h"
#include "nn/autograd.h"
#include "nn/ops.h"
#include "nn/threads.h"

using namespace roadfuse;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

double ms_since(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }

struct Source {
  std::string root, id;
};

struct Prepared {
  std::vector<float> planes;
  cv::Size full;
  double read_ms = 0, lidar_ms = 0, input_ms = 0;
};

data::DataOptions data_options(const std::string& lidar_resolution) {
  data::DataOptions d;
  d.inputs = {"rgb", "adi"};
  d.height = 128;
  d.width = 416;
  d.lidar.resolution = lidar_resolution;
  return d;
}

Prepared prepare(const Source& s, const data::DataOptions& d, const data::FrameSource& normaliser) {
  Prepared p;
  data::LoadTiming timing;
  data::LoadOptions load;
  load.ground_truth = false;
  load.maps = data::LidarMaps::for_inputs(d.inputs);
  load.timing = &timing;
  const data::Frame frame = data::load_frame(s.root, "training", s.id, data::lidar_image_options(d), load);
  p.read_ms = 1e3 * timing.read;
  p.lidar_ms = 1e3 * timing.lidar;
  const auto t = Clock::now();
  p.planes = data::network_input(frame, d, normaliser);
  p.input_ms = ms_since(t);
  p.full = frame.rgb.size();
  return p;
}

struct NetResult {
  double network_ms = 0, threshold_ms = 0;
  int road_pixels = 0;
};

NetResult run_network(fusion::FusionModel& model, const Prepared& p, const data::DataOptions& d) {
  NetResult r;
  const auto t0 = Clock::now();
  const nn::Tensor x = nn::Tensor::from_vector({1, model.input_channels(), d.height, d.width}, p.planes);
  nn::Tensor prob;
  {
    nn::NoGradGuard no_grad;
    prob = nn::sigmoid(model.forward(x));
  }
  r.network_ms = ms_since(t0);
  const auto t1 = Clock::now();
  cv::Mat full;
  cv::resize(cv::Mat(static_cast<int>(d.height), static_cast<int>(d.width), CV_32F, const_cast<float*>(prob.data())),
             full, p.full, 0, 0, cv::INTER_LINEAR);
  r.road_pixels = cv::countNonZero(full >= 0.5f);
  r.threshold_ms = ms_since(t1);
  return r;
}

double quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5)];
}

fusion::ModelOptions model_options(const std::string& name, nn::Precision precision) {
  fusion::ModelOptions o;
  o.precision = precision;
  o.inputs = {"rgb", "adi"};
  std::size_t digits = name.find_first_of("0123456789");
  if (digits == std::string::npos) throw std::runtime_error("bench_infer: model name " + name + " (e.g. early16)");
  o.topology = name.substr(0, digits);
  o.base = std::stoi(name.substr(digits));
  o.depth = 4;
  o.seed = 0;
  return o;
}

std::vector<std::string> split_list(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) out.push_back(item);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  nn::keep_freed_memory();  // as roadfuse does
  std::vector<int> thread_counts = {1, 2};
  std::vector<std::string> models = {"early16", "early32", "early64", "late16", "late32", "cross16", "cross32"};
  std::vector<std::string> resolutions = {"image", "network"};
  std::vector<nn::Precision> precisions = {nn::Precision::fp32};
  int frames = 40;
  std::string kitti = "tests/data/kitti";  // run from the source folder, as bench_lidar_images
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) throw std::runtime_error("bench_infer: " + arg + " needs a value");
      return argv[++i];
    };
    if (arg == "--threads") {
      thread_counts.clear();
      for (const auto& t : split_list(value())) thread_counts.push_back(std::stoi(t));
    } else if (arg == "--models") {
      models = split_list(value());
    } else if (arg == "--frames") {
      frames = std::stoi(value());
    } else if (arg == "--kitti") {
      kitti = value();
    } else if (arg == "--lidar-resolution") {
      resolutions = split_list(value());
    } else if (arg == "--precision") {
      precisions.clear();
      for (const auto& p : split_list(value())) precisions.push_back(nn::precision_from_name(p));
    } else {
      std::fprintf(stderr, "usage: bench_infer [--threads 1,2] [--models early16,...] [--frames N] [--kitti DIR] "
                           "[--lidar-resolution image,network] [--precision fp32,bf16]\n");
      return 2;
    }
  }
  // The frames: every one of --kitti's training frames and 8 synthetic ones.
  const fs::path synth_dir = fs::temp_directory_path() / ("bench_infer_" + std::to_string(::getpid()));
  data::SynthOptions so;
  so.frames = 8;
  so.seed = 3;
  data::write_synthetic_dataset(synth_dir.string(), so);
  std::vector<Source> sources;
  for (const std::string& id : data::list_frames(kitti, "training")) sources.push_back({kitti, id});
  for (const std::string& id : data::list_frames(synth_dir.string(), "training")) sources.push_back({synth_dir.string(), id});
  std::map<std::pair<std::string, std::string>, double> bar_fps;  // per resolution and precision
  std::vector<std::pair<int, std::string>> runs;
  for (int threads : thread_counts)
    for (const std::string& resolution : resolutions) runs.emplace_back(threads, resolution);
  std::vector<std::pair<nn::Precision, std::string>> benched;  // every model in each precision
  for (const nn::Precision precision : precisions)
    for (const std::string& name : models) benched.emplace_back(precision, name);
  for (const auto& [precision, name] : benched) {
    fusion::FusionModel model(model_options(name, precision));
    model.eval();
    const char* prec = nn::precision_name(precision);
    for (const auto& [threads, resolution] : runs) {  // the resolutions side by side
      const data::DataOptions d = data_options(resolution);
      const data::FrameSource normaliser = data::kitti_frame_source(d, kitti, "training");
      const char* res = resolution.c_str();
      nn::set_num_threads(threads);
      // Warm-up (first-touch allocations, caches).
      for (int w = 0; w < 3; ++w) run_network(model, prepare(sources[static_cast<std::size_t>(w) % sources.size()], d, normaliser), d);

      // Sequential: the stage times.
      std::vector<double> read, lidar, input, network, threshold, total;
      const auto seq_start = Clock::now();
      for (int f = 0; f < frames; ++f) {
        const auto t = Clock::now();
        const Prepared p = prepare(sources[static_cast<std::size_t>(f) % sources.size()], d, normaliser);
        const NetResult r = run_network(model, p, d);
        total.push_back(ms_since(t));
        read.push_back(p.read_ms);
        lidar.push_back(p.lidar_ms);
        input.push_back(p.input_ms);
        network.push_back(r.network_ms);
        threshold.push_back(r.threshold_ms);
      }
      const double seq_fps = frames / (ms_since(seq_start) / 1e3);
      std::printf("{\"bench\":\"infer\",\"model\":\"%s\",\"lidar_resolution\":\"%s\",\"precision\":\"%s\",\"threads\":%d,"
                  "\"mode\":\"sequential\",\"frames\":%d,\"fps\":%.2f,\"ms_median\":%.2f,\"ms_p95\":%.2f,\"read_ms\":%.2f,\"lidar_ms\":%.2f,"
                  "\"input_ms\":%.2f,\"network_ms\":%.2f,\"threshold_ms\":%.2f,\"network_ms_p95\":%.2f}\n",
                  name.c_str(), res, prec, threads, frames, seq_fps, quantile(total, 0.5), quantile(total, 0.95),
                  quantile(read, 0.5), quantile(lidar, 0.5), quantile(input, 0.5), quantile(network, 0.5),
                  quantile(threshold, 0.5), quantile(network, 0.95));
      std::fflush(stdout);

      // Pipelined: a loader thread ahead of the network by up to two frames.
      std::deque<Prepared> queue;
      std::mutex mu;
      std::condition_variable cv;
      const auto pipe_start = Clock::now();
      std::vector<double> latency;
      std::vector<Clock::time_point> started(static_cast<std::size_t>(frames));
      std::thread loader([&] {
        for (int f = 0; f < frames; ++f) {
          started[static_cast<std::size_t>(f)] = Clock::now();
          Prepared p = prepare(sources[static_cast<std::size_t>(f) % sources.size()], d, normaliser);
          std::unique_lock<std::mutex> lock(mu);
          cv.wait(lock, [&] { return queue.size() < 2; });
          queue.push_back(std::move(p));
          cv.notify_all();
        }
      });
      for (int f = 0; f < frames; ++f) {
        Prepared p;
        {
          std::unique_lock<std::mutex> lock(mu);
          cv.wait(lock, [&] { return !queue.empty(); });
          p = std::move(queue.front());
          queue.pop_front();
          cv.notify_all();
        }
        run_network(model, p, d);
        latency.push_back(ms_since(started[static_cast<std::size_t>(f)]));
      }
      loader.join();
      const double pipe_fps = frames / (ms_since(pipe_start) / 1e3);
      std::printf("{\"bench\":\"infer\",\"model\":\"%s\",\"lidar_resolution\":\"%s\",\"precision\":\"%s\",\"threads\":%d,"
                  "\"mode\":\"pipelined\",\"frames\":%d,\"fps\":%.2f,\"latency_ms_median\":%.2f,\"latency_ms_p95\":%.2f,\"speedup_vs_sequential\":%.2f}\n",
                  name.c_str(), res, prec, threads, frames, pipe_fps, quantile(latency, 0.5), quantile(latency, 0.95),
                  pipe_fps / seq_fps);
      std::fflush(stdout);
      // Frames in parallel: `threads` workers, each a whole frame at a time on one core (its own
      // copy of the model; the engine's tape and grad mode are per thread), no nested threads.
      double frames_fps = 0;
      if (threads > 1) {
        nn::set_num_threads(1);
        std::vector<std::unique_ptr<fusion::FusionModel>> copies;
        for (int w = 0; w < threads; ++w) {
          copies.push_back(std::make_unique<fusion::FusionModel>(model_options(name, precision)));
          copies.back()->eval();
        }
        std::atomic<int> next{0};
        std::vector<double> frame_ms(static_cast<std::size_t>(frames));
        const auto par_start = Clock::now();
        std::vector<std::thread> workers;
        for (int w = 0; w < threads; ++w)
          workers.emplace_back([&, w] {
            for (int f = next++; f < frames; f = next++) {
              const auto t = Clock::now();
              run_network(*copies[static_cast<std::size_t>(w)],
                          prepare(sources[static_cast<std::size_t>(f) % sources.size()], d, normaliser), d);
              frame_ms[static_cast<std::size_t>(f)] = ms_since(t);
            }
          });
        for (auto& t : workers) t.join();
        frames_fps = frames / (ms_since(par_start) / 1e3);
        std::printf("{\"bench\":\"infer\",\"model\":\"%s\",\"lidar_resolution\":\"%s\",\"precision\":\"%s\",\"threads\":%d,"
                    "\"mode\":\"frames_in_parallel\",\"frames\":%d,\"fps\":%.2f,\"latency_ms_median\":%.2f,\"latency_ms_p95\":%.2f,\"speedup_vs_sequential\":%.2f}\n",
                    name.c_str(), res, prec, threads, frames, frames_fps, quantile(frame_ms, 0.5), quantile(frame_ms, 0.95),
                    frames_fps / seq_fps);
        std::fflush(stdout);
      }
      if (name == "early16" && threads == 2) bar_fps[{resolution, prec}] = std::max(pipe_fps, frames_fps);
    }
  }
  for (const auto& [key, fps] : bar_fps)
    std::printf("{\"bench\":\"infer_summary\",\"bar\":\"early16 RGB+ADI 128x416 end to end, 2 threads, the faster of pipelined and frames in parallel\","
                "\"lidar_resolution\":\"%s\",\"precision\":\"%s\",\"fps\":%.2f,\"goal_fps\":30,\"met\":%s}\n",
                key.first.c_str(), key.second.c_str(), fps, fps >= 30 ? "true" : "false");
  std::error_code ignore;
  fs::remove_all(synth_dir, ignore);
  return 0;
}
