// The corruption benchmark (train/apply/robustness.h).
#include "train/apply/robustness.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <stdexcept>

#include "data/cache.h"
#include "data/corruptions.h"
#include "data/modality.h"
#include "eval/pictures.h"
#include "eval/report_html.h"
#include "eval/robustness_report.h"
#include "nn/atomic_file.h"
#include "nn/threads.h"
#include "train/core/checkpoint_io.h"
#include "train/core/config.h"
#include "train/core/outputs.h"
#include "train/apply/evaluate.h"
#include "eval/robustness_pictures.h"
#include "train/runs/runs.h"

namespace roadfuse::train {
namespace fs = std::filesystem;
namespace {

// Network inputs held in memory (the corrupted test frames of one model). Only the inputs are
// read: score_frames compares with the full-resolution ground truth (read once per frame into
// the TruthCaches below), so the training-resolution masks are left at 0.
class MemorySamples : public SampleSet {
 public:
  MemorySamples(int channels, int height, int width) : channels_(channels), height_(height), width_(width) {}
  int64_t size() const override { return static_cast<int64_t>(inputs_.size()); }
  int channels() const override { return channels_; }
  int height() const override { return height_; }
  int width() const override { return width_; }
  void copy(int64_t i, int, float* input, float* road, float* valid) const override {
    const std::vector<float>& x = inputs_.at(static_cast<std::size_t>(i));
    std::copy(x.begin(), x.end(), input);
    const std::size_t plane = static_cast<std::size_t>(height_) * static_cast<std::size_t>(width_);
    std::fill_n(road, plane, 0.0f);
    std::fill_n(valid, plane, 0.0f);
  }
  std::string source_id(int64_t i) const override { return ids_.at(static_cast<std::size_t>(i)); }
  std::string category(int64_t i) const override { return categories_.at(static_cast<std::size_t>(i)); }

  void resize(std::size_t n) {
    inputs_.resize(n);
    ids_.resize(n);
    categories_.resize(n);
  }
  void set(std::size_t i, std::vector<float> input, std::string id, std::string category) {
    inputs_[i] = std::move(input);
    ids_[i] = std::move(id);
    categories_[i] = std::move(category);
  }

 private:
  int channels_, height_, width_;
  std::vector<std::vector<float>> inputs_;
  std::vector<std::string> ids_, categories_;
};

// A model with its test frames.
struct Scored {
  LoadedModel loaded;
  Dataset dataset;
  data::FrameSource source;            // for its normalisation
  std::vector<std::string> test_ids, test_categories;
  std::string frames_key;              // models with the same key read the same corrupted frames
};

Scored load_scored(const ModelSpec& spec, const RobustnessOptions& options) {
  Scored m;
  m.loaded = load_model(spec, options.overrides);
  m.dataset = open_dataset(m.loaded.run.data);
  m.source = data::kitti_frame_source(m.loaded.run.data);
  for (int64_t i : m.dataset.test) {
    m.test_ids.push_back(m.dataset.samples->source_id(i));
    m.test_categories.push_back(m.dataset.samples->category(i));
  }
  if (m.test_ids.empty())
    throw std::runtime_error(spec.checkpoint + ": its data config holds no test frames (data.test_frames is 0)");
  m.frames_key = fs::absolute(m.loaded.run.data.root).lexically_normal().string() + "|" +
                 data::lidar_images_key(data::lidar_image_options(m.loaded.run.data));
  return m;
}

// Perspective and (when there is one) BEV metrics of the pooled "all" category.
nlohmann::json pooled(const FrameScores& scores) {
  nlohmann::json out;
  const nlohmann::json all = scores_to_json(scores);
  out["perspective"] = all.at("perspective").at("all");
  if (all.contains("bev") && all.at("bev").contains("all")) out["bev"] = all.at("bev").at("all");
  return out;
}

// Ground truth and BEV transforms by dataset root, read and built once for every model and cell.
using TruthCaches = std::map<std::string, FrameTruthCache>;

FrameScores score(Scored& m, const Subset& subset, const RobustnessOptions& options,
                  TruthCaches& truth) {
  FrameScoring scoring;
  scoring.truth = &truth[fs::absolute(m.dataset.root).lexically_normal().string()];
  scoring.dataset_root = m.dataset.root;
  scoring.bev = options.bev;
  scoring.view = m.loaded.run.data.view;
  scoring.batch = m.loaded.run.train.batch;
  return score_frames(*m.loaded.model, subset, scoring);
}

}  // namespace

nlohmann::json run_robustness(const std::vector<ModelSpec>& specs,
                              const RobustnessOptions& options, const std::string& out_dir) {
  if (specs.empty()) throw std::runtime_error("robustness: no model to score");
  for (const std::string& name : options.corruptions) data::corruption(name, "--corruptions");
  for (int s : options.severities) data::check_severity(s, "--severities");
  std::vector<Scored> models;
  for (const ModelSpec& spec : specs) models.push_back(load_scored(spec, options));
  std::vector<std::string> roots;
  for (const Scored& m : models) roots.push_back(m.dataset.root);
  check_output_folder(out_dir, "--out", "robustness", roots, options.force);

  nlohmann::json report;
  report["seed"] = options.seed;
  report["split"] = "test";
  report["severities"] = options.severities;
  report["corruptions"] = nlohmann::json::array();
  for (const std::string& name : options.corruptions) {
    const data::CorruptionInfo& info = data::corruption(name);
    report["corruptions"].push_back({{"name", name},
                                     {"parameter", std::string(info.parameter)},
                                     {"severity", info.severity},
                                     {"description", std::string(info.description)}});
  }
  report["models"] = nlohmann::json::array();
  TruthCaches truth;
  for (Scored& m : models) {
    std::cerr << "robustness: " << m.loaded.spec.name << ": clean\n";
    nlohmann::json row;
    row["name"] = m.loaded.spec.name;
    row["checkpoint"] = m.loaded.spec.checkpoint;
    row["inputs"] = inputs_text(m.loaded.run.data.inputs);
    row["topology"] = m.loaded.run.model.topology;
    row["frames"] = m.test_ids.size();
    row["clean"] = pooled(score(m, m.dataset.subset(m.dataset.test), options, truth));
    row["corruptions"] = nlohmann::json::object();
    report["models"].push_back(row);
  }

  // A camera-only corruption leaves the point cloud and calib alone: its LiDAR maps are the
  // clean ones, computed here once per frame (per data.root and data.lidar) and reused for every
  // camera cell, keeping only the maps some model of the group reads.
  std::map<std::string, std::map<std::string, data::Frame>> clean_lidar;  // frames_key -> id -> maps
  bool any_camera = false;
  for (const std::string& name : options.corruptions)
    any_camera |= data::corruption(name).sensors == data::CorruptionSensors::Camera;
  if (any_camera) {
    std::map<std::string, std::vector<std::size_t>> groups;
    for (std::size_t k = 0; k < models.size(); ++k) groups[models[k].frames_key].push_back(k);
    for (const auto& group : groups) {
      // Plain references, not a structured binding: OpenMP regions (and clang 14) cannot
      // capture structured bindings.
      const std::string& key = group.first;
      const std::vector<std::size_t>& members = group.second;
      std::vector<std::string> ids;
      std::set<std::string> maps;
      for (std::size_t k : members) {
        for (const std::string& id : models[k].test_ids)
          if (std::find(ids.begin(), ids.end(), id) == ids.end()) ids.push_back(id);
        for (const std::string& input : models[k].loaded.run.data.inputs) maps.insert(input);
      }
      const Scored& first = models[members.front()];
      std::vector<data::Frame> frames(ids.size());
      std::string error;
#pragma omp parallel for schedule(dynamic) num_threads(nn::num_threads())
      for (std::size_t f = 0; f < ids.size(); ++f) {
        try {
          data::Frame frame = data::load_corrupted_frame(first.loaded.run.data.root, "training", ids[f],
                                                         data::lidar_image_options(first.loaded.run.data), "night", 0, options.seed).frame;
          for (auto it = frame.lidar.begin(); it != frame.lidar.end();)
            it = maps.count(it->first) ? std::next(it) : frame.lidar.erase(it);
          frame.rgb = frame.road = frame.valid = cv::Mat();
          frames[f] = std::move(frame);
        } catch (const std::exception& e) {
#pragma omp critical
          if (error.empty()) error = e.what();
        }
      }
      if (!error.empty()) throw std::runtime_error(error);
      for (std::size_t f = 0; f < ids.size(); ++f) clean_lidar[key][ids[f]] = std::move(frames[f]);
    }
  }

  for (const std::string& name : options.corruptions) {
    const data::CorruptionInfo& info = data::corruption(name);
    const bool camera_only = info.sensors == data::CorruptionSensors::Camera;
    std::vector<bool> affected(models.size());
    for (std::size_t k = 0; k < models.size(); ++k) {
      affected[k] = data::corruption_affects(info, models[k].loaded.run.data.inputs);
      report["models"][k]["corruptions"][name] = {{"applies", bool(affected[k])},
                                                  {"severities", nlohmann::json::object()}};
    }
    for (int severity : options.severities) {
      std::cerr << "robustness: " << name << " severity " << severity << "\n";
      std::vector<std::unique_ptr<MemorySamples>> sets(models.size());
      // Frames are read once per group of models sharing data.root and data.lidar.
      std::map<std::string, std::vector<std::size_t>> groups;
      for (std::size_t k = 0; k < models.size(); ++k)
        if (affected[k]) {
          groups[models[k].frames_key].push_back(k);
          const data::DataOptions& d = models[k].loaded.run.data;
          sets[k] = std::make_unique<MemorySamples>(data::input_channels(d.inputs), d.height, d.width);
          sets[k]->resize(models[k].test_ids.size());
        }
      for (const auto& group : groups) {
        // Plain references, not a structured binding: OpenMP regions (and clang 14) cannot
        // capture structured bindings.
        const std::string& key = group.first;
        const std::vector<std::size_t>& members = group.second;
        std::vector<std::string> ids;
        for (std::size_t k : members)
          for (const std::string& id : models[k].test_ids)
            if (std::find(ids.begin(), ids.end(), id) == ids.end()) ids.push_back(id);
        const Scored& first = models[members.front()];
        const std::map<std::string, data::Frame>* clean = camera_only ? &clean_lidar.at(key) : nullptr;
        std::string error;
        // Each frame depends only on its own seed, so the thread count changes nothing.
#pragma omp parallel for schedule(dynamic) num_threads(nn::num_threads())
        for (std::size_t f = 0; f < ids.size(); ++f) {
          try {
            const data::CorruptedFrame cf = data::load_corrupted_frame(
                first.loaded.run.data.root, "training", ids[f], data::lidar_image_options(first.loaded.run.data), name, severity, options.seed,
                clean ? &clean->at(ids[f]) : nullptr);
            for (std::size_t k : members) {
              const Scored& m = models[k];
              const auto at = std::find(m.test_ids.begin(), m.test_ids.end(), ids[f]);
              if (at == m.test_ids.end()) continue;
              const std::size_t slot = static_cast<std::size_t>(at - m.test_ids.begin());
              // Only the model's own inputs are resized and packed (the input planes do not
              // depend on the other maps, the masks or lidar_valid; MemorySamples keeps none).
              data::CorruptedFrame own = cf;  // cv::Mat headers, no pixel copies
              own.frame.road = own.frame.valid = own.frame.lidar_valid = cv::Mat();
              for (auto it = own.frame.lidar.begin(); it != own.frame.lidar.end();) {
                const auto& in = m.loaded.run.data.inputs;
                it = std::find(in.begin(), in.end(), it->first) != in.end() ? std::next(it)
                                                                             : own.frame.lidar.erase(it);
              }
              sets[k]->set(slot, data::corrupted_network_input(own, m.loaded.run.data, m.source), ids[f],
                           m.test_categories[slot]);
            }
          } catch (const std::exception& e) {
#pragma omp critical
            if (error.empty()) error = e.what();
          }
        }
        if (!error.empty()) throw std::runtime_error(error);
      }
      for (std::size_t k = 0; k < models.size(); ++k) {
        if (!affected[k]) continue;
        Subset subset{sets[k].get(), {}};
        for (int64_t i = 0; i < sets[k]->size(); ++i) subset.indices.push_back(i);
        report["models"][k]["corruptions"][name]["severities"][std::to_string(severity)] =
            pooled(score(models[k], subset, options, truth));
      }
    }
  }
  for (nlohmann::json& row : report["models"]) eval::summarise_robustness(row, options.corruptions, options.severities);

  mark_output_folder(out_dir, "--out", "robustness");
  nn::write_file_atomic(out_dir + "/robustness.json", report.dump(2) + "\n");
  nn::write_file_atomic(out_dir + "/robustness.csv", eval::robustness_csv(report));
  nn::write_file_atomic(out_dir + "/robustness.md", eval::robustness_markdown(report));
  eval::write_png_atomic(out_dir + "/heatmap.png", eval::robustness_heatmap(report, "perspective"));
  if (options.contact_sheet && !models.front().test_ids.empty()) {
    const Scored& m = models.front();
    eval::write_png_atomic(out_dir + "/contact_sheet.png",
                           eval::corruption_contact_sheet(m.loaded.run.data.root, m.test_ids.front(), data::lidar_image_options(m.loaded.run.data),
                                                    options.corruptions, options.severities, options.seed));
  }
  eval::write_report_html(out_dir, eval::ReportKind::robustness);
  return report;
}

}  // namespace roadfuse::train
