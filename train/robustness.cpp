// The corruption benchmark (train/robustness.h).
#include "train/robustness.h"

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
#include "nn/atomic_file.h"
#include "nn/threads.h"
#include "train/checkpoint_io.h"
#include "train/config.h"
#include "train/evaluate.h"
#include "train/robustness_pictures.h"
#include "train/runs.h"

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

struct LoadedModel {
  RobustnessModel spec;
  RunConfig run;
  std::unique_ptr<fusion::FusionModel> model;
  Dataset dataset;
  data::FrameSource source;            // for its normalisation
  std::vector<std::string> test_ids, test_categories;
  std::string frames_key;              // models with the same key read the same corrupted frames
};

LoadedModel load_model(const RobustnessModel& spec, const RobustnessOptions& options) {
  LoadedModel m;
  m.spec = spec;
  CheckpointModel loaded = load_checkpoint_model(spec.checkpoint, options.overrides);
  m.run = std::move(loaded.run);
  m.model = std::move(loaded.model);
  m.dataset = open_dataset(m.run.data);
  m.source = data::kitti_frame_source(m.run.data);
  for (int64_t i : m.dataset.test) {
    m.test_ids.push_back(m.dataset.samples->source_id(i));
    m.test_categories.push_back(m.dataset.samples->category(i));
  }
  if (m.test_ids.empty())
    throw std::runtime_error(spec.checkpoint + ": its data config holds no test frames (data.test_frames is 0)");
  m.frames_key = fs::absolute(m.run.data.root).lexically_normal().string() + "|" +
                 data::lidar_images_key(data::lidar_image_options(m.run.data));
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

FrameScores score(LoadedModel& m, const Subset& subset, const RobustnessOptions& options,
                  TruthCaches& truth) {
  FrameScoring scoring;
  scoring.truth = &truth[fs::absolute(m.dataset.root).lexically_normal().string()];
  scoring.dataset_root = m.dataset.root;
  scoring.bev = options.bev;
  scoring.batch = m.run.train.batch;
  return score_frames(*m.model, subset, scoring);
}

std::vector<std::string> views_of(const nlohmann::json& report) {
  std::vector<std::string> views = {"perspective"};
  for (const auto& model : report.at("models"))
    if (model.at("clean").contains("bev")) return {"perspective", "bev"};
  return views;
}

std::string percent(const nlohmann::json& value) {
  if (value.is_null()) return "n/a";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2f", 100 * value.get<double>());
  return buf;
}

// Mean MaxF over severities, relative robustness, and the means over corruptions, per view.
void summarise(nlohmann::json& model, const std::vector<std::string>& corruptions,
               const std::vector<int>& severities) {
  for (const std::string view : {"perspective", "bev"}) {
    if (!model.at("clean").contains(view)) continue;
    const double clean = model.at("clean").at(view).at("maxf").get<double>();
    double sum_mean = 0, sum_relative = 0;
    int counted = 0;
    for (const std::string& name : corruptions) {
      nlohmann::json& c = model.at("corruptions").at(name);
      if (!c.at("applies").get<bool>()) continue;
      double sum = 0;
      int n = 0;
      for (int s : severities) {
        if (s == 0) continue;  // the identity: a check, not a corrupted score
        const nlohmann::json& cell = c.at("severities").at(std::to_string(s));
        if (!cell.contains(view)) continue;
        sum += cell.at(view).at("maxf").get<double>();
        ++n;
      }
      if (n == 0) continue;
      const double mean = sum / n;
      c["mean_maxf"][view] = mean;
      c["relative"][view] = clean > 0 ? nlohmann::json(mean / clean) : nlohmann::json();
      sum_mean += mean;
      if (clean > 0) sum_relative += mean / clean;
      ++counted;
    }
    model["mean_maxf"][view] = counted ? nlohmann::json(sum_mean / counted) : nlohmann::json();
    model["mean_relative"][view] =
        counted && clean > 0 ? nlohmann::json(sum_relative / counted) : nlohmann::json();
  }
}

std::string folder_name_of(const fs::path& checkpoint) {
  // A bare file name (a checkpoint in the working folder) is named by itself.
  if (!checkpoint.has_parent_path()) return checkpoint.stem().string();
  fs::path dir = checkpoint.parent_path();
  if (dir.filename().string().rfind("fold_", 0) == 0 && dir.has_parent_path()) dir = dir.parent_path();
  const std::string name = fs::absolute(dir).lexically_normal().filename().string();
  return name.empty() ? checkpoint.string() : name;
}

}  // namespace

std::vector<RobustnessModel> models_of_checkpoints(const std::vector<std::string>& checkpoints) {
  std::vector<RobustnessModel> models;
  std::map<std::string, int> count;
  for (const std::string& c : checkpoints) ++count[folder_name_of(c)];
  for (const std::string& c : checkpoints) {
    const std::string name = folder_name_of(c);
    models.push_back({count[name] > 1 ? c : name, c});
  }
  return models;
}

std::vector<RobustnessModel> models_of_run(const std::string& run_dir, int fold) {
  if (!fs::is_directory(run_dir)) throw std::runtime_error(run_dir + ": --run: no such run folder");
  const std::string fold_dir = "fold_" + std::to_string(fold);
  if (fs::exists(fs::path(run_dir) / "best.safetensors"))
    return models_of_checkpoints({(fs::path(run_dir) / "best.safetensors").string()});
  if (fs::exists(fs::path(run_dir) / fold_dir / "best.safetensors"))
    return models_of_checkpoints({(fs::path(run_dir) / fold_dir / "best.safetensors").string()});
  std::vector<std::string> found;
  for (const auto& entry : fs::directory_iterator(run_dir)) {
    if (!entry.is_directory()) continue;
    const fs::path in_fold = entry.path() / fold_dir / "best.safetensors";
    const fs::path direct = entry.path() / "best.safetensors";  // `train --fold K --out <run>/<model>`
    if (fs::exists(in_fold)) found.push_back(in_fold.string());
    else if (fs::exists(direct)) found.push_back(direct.string());
  }
  std::sort(found.begin(), found.end());
  if (found.empty())
    throw std::runtime_error(run_dir + ": --run: no best.safetensors, " + fold_dir +
                             "/best.safetensors, <model>/" + fold_dir +
                             "/best.safetensors or <model>/best.safetensors (a train, cv or ablate run folder)");
  return models_of_checkpoints(found);
}

nlohmann::json run_robustness(const std::vector<RobustnessModel>& specs,
                              const RobustnessOptions& options, const std::string& out_dir) {
  if (specs.empty()) throw std::runtime_error("robustness: no model to score");
  for (const std::string& name : options.corruptions) data::corruption(name, "--corruptions");
  for (int s : options.severities) data::check_severity(s, "--severities");
  std::vector<LoadedModel> models;
  for (const RobustnessModel& spec : specs) models.push_back(load_model(spec, options));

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
  for (LoadedModel& m : models) {
    std::cerr << "robustness: " << m.spec.name << ": clean\n";
    nlohmann::json row;
    row["name"] = m.spec.name;
    row["checkpoint"] = m.spec.checkpoint;
    row["inputs"] = inputs_text(m.run.data.inputs);
    row["topology"] = m.run.model.topology;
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
        for (const std::string& input : models[k].run.data.inputs) maps.insert(input);
      }
      const LoadedModel& first = models[members.front()];
      std::vector<data::Frame> frames(ids.size());
      std::string error;
#pragma omp parallel for schedule(dynamic) num_threads(nn::num_threads())
      for (std::size_t f = 0; f < ids.size(); ++f) {
        try {
          data::Frame frame = data::load_corrupted_frame(first.run.data.root, "training", ids[f],
                                                         data::lidar_image_options(first.run.data), "night", 0, options.seed).frame;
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
      affected[k] = data::corruption_affects(info, models[k].run.data.inputs);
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
          const data::DataOptions& d = models[k].run.data;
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
        const LoadedModel& first = models[members.front()];
        const std::map<std::string, data::Frame>* clean = camera_only ? &clean_lidar.at(key) : nullptr;
        std::string error;
        // Each frame depends only on its own seed, so the thread count changes nothing.
#pragma omp parallel for schedule(dynamic) num_threads(nn::num_threads())
        for (std::size_t f = 0; f < ids.size(); ++f) {
          try {
            const data::CorruptedFrame cf = data::load_corrupted_frame(
                first.run.data.root, "training", ids[f], data::lidar_image_options(first.run.data), name, severity, options.seed,
                clean ? &clean->at(ids[f]) : nullptr);
            for (std::size_t k : members) {
              const LoadedModel& m = models[k];
              const auto at = std::find(m.test_ids.begin(), m.test_ids.end(), ids[f]);
              if (at == m.test_ids.end()) continue;
              const std::size_t slot = static_cast<std::size_t>(at - m.test_ids.begin());
              // Only the model's own inputs are resized and packed (the input planes do not
              // depend on the other maps, the masks or lidar_valid; MemorySamples keeps none).
              data::CorruptedFrame own = cf;  // cv::Mat headers, no pixel copies
              own.frame.road = own.frame.valid = own.frame.lidar_valid = cv::Mat();
              for (auto it = own.frame.lidar.begin(); it != own.frame.lidar.end();) {
                const auto& in = m.run.data.inputs;
                it = std::find(in.begin(), in.end(), it->first) != in.end() ? std::next(it)
                                                                             : own.frame.lidar.erase(it);
              }
              sets[k]->set(slot, data::corrupted_network_input(own, m.run.data, m.source), ids[f],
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
  for (nlohmann::json& row : report["models"]) summarise(row, options.corruptions, options.severities);

  fs::create_directories(out_dir);
  nn::write_file_atomic(out_dir + "/robustness.json", report.dump(2) + "\n");
  nn::write_file_atomic(out_dir + "/robustness.csv", robustness_csv(report));
  nn::write_file_atomic(out_dir + "/robustness.md", robustness_markdown(report));
  eval::write_png_atomic(out_dir + "/heatmap.png", robustness_heatmap(report, "perspective"));
  if (options.contact_sheet && !models.front().test_ids.empty()) {
    const LoadedModel& m = models.front();
    eval::write_png_atomic(out_dir + "/contact_sheet.png",
                           corruption_contact_sheet(m.run.data.root, m.test_ids.front(), data::lidar_image_options(m.run.data),
                                                    options.corruptions, options.severities, options.seed));
  }
  eval::write_report_html(out_dir, eval::ReportKind::robustness);
  return report;
}

std::string robustness_markdown(const nlohmann::json& report) {
  std::ostringstream md;
  std::vector<std::string> names;
  for (const auto& c : report.at("corruptions")) names.push_back(c.at("name").get<std::string>());
  std::string severities;
  for (const auto& s : report.at("severities")) severities += (severities.empty() ? "" : ", ") + std::to_string(s.get<int>());
  md << "# Robustness\n\n"
     << "Test split, seed " << report.at("seed").get<uint64_t>() << ", severities " << severities
     << ". MaxF in %; a corruption's cell is the mean over its severities (1-5; severity 0, the "
        "identity, is listed per severity but not averaged); \"rel\" is relative "
        "robustness (corrupted MaxF / clean MaxF, in %); \"n/a\": the model has no input that "
        "the corruption changes. The mean columns average the corruptions that apply.\n";
  auto header = [&](const std::string& first) {
    md << "| Model | inputs | " << first;
    for (const auto& n : names) md << " | " << n;
    md << " | mean |\n|---|---|---:";
    for (std::size_t i = 0; i <= names.size(); ++i) md << "|---:";
    md << "|\n";
  };
  for (const std::string& view : views_of(report)) {
    const std::string title = view == "bev" ? "bird's-eye view" : "perspective view";
    // One table per measure: the clean MaxF, then each corruption's `cell` and the model's `mean`.
    auto table = [&](const std::string& heading, const char* clean_header, const char* cell,
                     const char* mean) {
      md << "\n## " << heading << ", " << title << "\n\n";
      header(clean_header);
      for (const auto& m : report.at("models")) {
        md << "| " << m.at("name").get<std::string>() << " | " << m.at("inputs").get<std::string>() << " | "
           << percent(m.at("clean").contains(view) ? m.at("clean").at(view).at("maxf") : nlohmann::json());
        for (const auto& n : names) {
          const auto& c = m.at("corruptions").at(n);
          md << " | " << (c.contains(cell) && c.at(cell).contains(view) ? percent(c.at(cell).at(view)) : "n/a");
        }
        md << " | " << (m.contains(mean) && m.at(mean).contains(view) ? percent(m.at(mean).at(view)) : "n/a") << " |\n";
      }
    };
    table("MaxF", "clean", "mean_maxf", "mean_maxf");
    table("Relative robustness (rel)", "clean MaxF", "relative", "mean_relative");
  }
  md << "\n## Per severity, perspective view (MaxF %)\n";
  for (const auto& m : report.at("models")) {
    md << "\n### " << m.at("name").get<std::string>() << "\n\n| corruption | parameter";
    for (const auto& s : report.at("severities")) md << " | " << s.get<int>();
    md << " | mean |\n|---|---";
    for (std::size_t i = 0; i <= report.at("severities").size(); ++i) md << "|---:";
    md << "|\n";
    for (const auto& c : report.at("corruptions")) {
      const std::string n = c.at("name").get<std::string>();
      const auto& mc = m.at("corruptions").at(n);
      md << "| " << n << " | " << c.at("parameter").get<std::string>();
      for (const auto& s : report.at("severities")) {
        const std::string key = std::to_string(s.get<int>());
        md << " | " << (mc.at("severities").contains(key) ? percent(mc.at("severities").at(key).at("perspective").at("maxf")) : "n/a");
      }
      md << " | " << (mc.contains("mean_maxf") ? percent(mc.at("mean_maxf").at("perspective")) : "n/a") << " |\n";
    }
  }
  return md.str();
}

std::string robustness_csv(const nlohmann::json& report) {
  // Long format: one row per model, view, corruption and severity ("clean" and "mean" rows too).
  std::ostringstream csv;
  csv << "model,inputs,view,corruption,severity,maxf,ap,precision,recall,iou,relative\n";
  auto number = [](const nlohmann::json& v) {
    if (v.is_null()) return std::string("n/a");
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6f", v.get<double>());
    return std::string(buf);
  };
  auto metrics = [&](const nlohmann::json& m) {
    return number(m.at("maxf")) + "," + number(m.at("ap")) + "," + number(m.at("precision")) + "," +
           number(m.at("recall")) + "," + number(m.at("iou"));
  };
  for (const auto& m : report.at("models")) {
    const std::string prefix = m.at("name").get<std::string>() + "," + m.at("inputs").get<std::string>() + ",";
    for (const std::string view : {"perspective", "bev"}) {
      if (!m.at("clean").contains(view)) continue;
      const double clean = m.at("clean").at(view).at("maxf").get<double>();
      csv << prefix << view << ",clean,0," << metrics(m.at("clean").at(view)) << ",1.000000\n";
      for (const auto& c : report.at("corruptions")) {
        const std::string n = c.at("name").get<std::string>();
        const auto& mc = m.at("corruptions").at(n);
        for (const auto& s : report.at("severities")) {
          const std::string key = std::to_string(s.get<int>());
          csv << prefix << view << "," << n << "," << key << ",";
          if (!mc.at("applies").get<bool>() || !mc.at("severities").at(key).contains(view)) {
            csv << "n/a,n/a,n/a,n/a,n/a,n/a\n";
            continue;
          }
          const auto& cell = mc.at("severities").at(key).at(view);
          csv << metrics(cell) << ","
              << (clean > 0 ? number(cell.at("maxf").get<double>() / clean) : "n/a") << "\n";
        }
        const bool has = mc.contains("mean_maxf") && mc.at("mean_maxf").contains(view);
        csv << prefix << view << "," << n << ",mean," << (has ? number(mc.at("mean_maxf").at(view)) : "n/a")
            << ",,,,," << (has ? number(mc.at("relative").at(view)) : "n/a") << "\n";
      }
      const bool has = m.contains("mean_maxf") && m.at("mean_maxf").contains(view);
      csv << prefix << view << ",mean,mean," << (has ? number(m.at("mean_maxf").at(view)) : "n/a") << ",,,,,"
          << (has ? number(m.at("mean_relative").at(view)) : "n/a") << "\n";
    }
  }
  return csv.str();
}

}  // namespace roadfuse::train
