// `roadfuse ensemble` (train/ensemble.h).
#include "train/ensemble.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>
#include <stdexcept>

#include "data/kitti.h"
#include "eval/bev.h"
#include "eval/pictures.h"
#include "eval/report_html.h"
#include "eval/report.h"
#include "nn/atomic_file.h"
#include "nn/threads.h"
#include "train/checkpoint_io.h"
#include "train/config.h"
#include "train/evaluate.h"
#include "train/robustness.h"
#include "train/runs.h"

namespace roadfuse::train {
namespace fs = std::filesystem;
namespace {

struct Loaded {
  EnsembleMember spec;
  RunConfig run;
  std::unique_ptr<fusion::FusionModel> model;
  Dataset dataset;
  double val_maxf = -1;
  std::map<std::string, int64_t> scored_sample;  // frame id -> its sample in the scored split
  std::vector<std::string> scored_ids;           // in the member's order
};

Loaded load_member(const EnsembleMember& spec, const EnsembleOptions& options) {
  Loaded m;
  m.spec = spec;
  CheckpointModel loaded = load_checkpoint_model(spec.checkpoint, options.overrides);
  m.run = std::move(loaded.run);
  m.model = std::move(loaded.model);
  m.val_maxf = loaded.state.best_val_maxf;
  m.dataset = open_dataset(m.run.data);
  const int fold = loaded.state.fold;  // -1: the plain train/val split
  if (options.split == "val" && fold >= static_cast<int>(m.dataset.fold_val.size()))
    throw std::runtime_error(spec.checkpoint + ": trained on fold " + std::to_string(fold) + ", its data config has " +
                             std::to_string(m.dataset.fold_val.size()) + " folds");
  const std::vector<int64_t>& split =
      options.split == "test" ? m.dataset.test
      : fold >= 0              ? m.dataset.fold_val[static_cast<std::size_t>(fold)]
                               : m.dataset.val;
  for (int64_t i : split) {
    if (!m.dataset.samples->is_original(i)) continue;
    const std::string id = m.dataset.samples->source_id(i);
    if (m.scored_sample.emplace(id, i).second) m.scored_ids.push_back(id);
  }
  if (m.scored_ids.empty())
    throw std::runtime_error(spec.checkpoint + ": its data config holds no " + options.split + " frames");
  return m;
}

std::string normal_root(const std::string& root) { return fs::absolute(root).lexically_normal().string(); }

// The members' metrics averaged field by field, per view and category present in all of them.
nlohmann::json mean_of_members(const nlohmann::json& members) {
  nlohmann::json out = nlohmann::json::object();
  const nlohmann::json& first = members.front().at("scores");
  for (const auto& [view, categories] : first.items())
    for (const auto& [category, metrics] : categories.items()) {
      bool everywhere = true;
      for (const auto& m : members)
        everywhere &= m.at("scores").contains(view) && m.at("scores").at(view).contains(category);
      if (!everywhere) continue;
      nlohmann::json mean = nlohmann::json::object();
      for (const char* key : {"maxf", "ap", "precision", "recall", "iou"}) {
        double sum = 0;
        for (const auto& m : members) sum += m.at("scores").at(view).at(category).at(key).get<double>();
        mean[key] = sum / static_cast<double>(members.size());
      }
      out[view][category] = mean;
    }
  return out;
}

std::string percent(const nlohmann::json& v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2f", 100 * v.get<double>());
  return buf;
}

}  // namespace

std::vector<EnsembleMember> ensemble_members_of_checkpoints(const std::vector<std::string>& checkpoints) {
  std::vector<EnsembleMember> out;
  for (const RobustnessModel& m : models_of_checkpoints(checkpoints)) out.push_back({m.name, m.checkpoint});
  return out;
}

std::vector<EnsembleMember> ensemble_members_of_run(const std::string& run_dir, int fold) {
  if (!fs::is_directory(run_dir)) throw std::runtime_error(run_dir + ": --run: no such run folder");
  std::vector<std::pair<int, EnsembleMember>> folds;
  for (const auto& entry : fs::directory_iterator(run_dir)) {
    const std::string name = entry.path().filename().string();
    if (!entry.is_directory() || name.rfind("fold_", 0) != 0) continue;
    const std::string digits = name.substr(5);
    if (digits.empty() || digits.find_first_not_of("0123456789") != std::string::npos) continue;
    const fs::path best = entry.path() / "best.safetensors";
    if (fs::exists(best)) folds.push_back({std::stoi(digits), {name, best.string()}});
  }
  if (!folds.empty()) {  // a cv run: every fold
    std::sort(folds.begin(), folds.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    std::vector<EnsembleMember> out;
    for (auto& f : folds) out.push_back(std::move(f.second));
    return out;
  }
  std::vector<EnsembleMember> out;
  for (const RobustnessModel& m : models_of_run(run_dir, fold)) out.push_back({m.name, m.checkpoint});
  return out;
}

std::vector<double> validation_weights(const std::vector<std::string>& checkpoints,
                                       const std::vector<double>& val_maxf) {
  for (std::size_t k = 0; k < checkpoints.size(); ++k)
    if (!(val_maxf.at(k) > 0))
      throw std::runtime_error(checkpoints[k] + ": holds no validation MaxF to weight it by "
                               "(give the weights: --weights W1,W2,...)");
  return val_maxf;
}

nlohmann::json run_ensemble(const std::vector<EnsembleMember>& specs, const EnsembleOptions& options,
                            const std::string& out_dir) {
  if (specs.empty()) throw std::runtime_error("ensemble: no member to merge");
  std::vector<Loaded> members;
  for (const EnsembleMember& spec : specs) members.push_back(load_member(spec, options));
  const std::size_t n = members.size();

  // Weights: given, or each member's validation MaxF.
  eval::MergeOptions merge = options.merge;
  if (merge.method == eval::MergeMethod::Weighted && merge.weights.empty()) {
    std::vector<std::string> checkpoints;
    std::vector<double> val_maxf;
    for (const Loaded& m : members) {
      checkpoints.push_back(m.spec.checkpoint);
      val_maxf.push_back(m.val_maxf);
    }
    merge.weights = validation_weights(checkpoints, val_maxf);
  }
  if (merge.method != eval::MergeMethod::Weighted) merge.weights.clear();
  merge.thresholds.assign(n, 0);  // set below from the members' scores
  eval::check_merge_options(merge, n);

  // The frames: in every member's test split, from one dataset root.
  const std::string root = members.front().dataset.root;
  for (const Loaded& m : members)
    if (normal_root(m.dataset.root) != normal_root(root))
      throw std::runtime_error("ensemble: " + m.spec.checkpoint + ": data.root is " + m.dataset.root + ", " +
                               members.front().spec.checkpoint + "'s is " + root +
                               " (members are scored on the same frames: --set data.root=DIR)");
  std::vector<std::string> ids, categories;
  for (const std::string& id : members.front().scored_ids) {
    bool everywhere = true;
    for (const Loaded& m : members) everywhere &= m.scored_sample.count(id) > 0;
    if (!everywhere) continue;
    ids.push_back(id);
    categories.push_back(members.front().dataset.samples->category(members.front().scored_sample.at(id)));
  }
  if (ids.empty())
    throw std::runtime_error("ensemble: the members' " + options.split + " splits share no frame" +
                             (options.split == "val" ? std::string(" (the folds of a cv run validate on different frames: use --split test)")
                                                     : std::string(" (data.split, data.test_frames)")));
  for (const Loaded& m : members)
    if (m.scored_ids.size() != ids.size())
      std::cerr << "ensemble: " << m.spec.name << ": " << m.scored_ids.size() << " " << options.split << " frames, " << ids.size()
                << " of them in every member's " << options.split << " split are scored\n";

  // Pass 1: each member as `eval` scores it, keeping its full-resolution bytes.
  FrameTruthCache truth;
  std::vector<std::vector<cv::Mat>> maps(n);
  nlohmann::json report;
  report["method"] = eval::merge_method_name(merge.method);
  report["split"] = options.split;
  report["frames"] = ids;
  report["members"] = nlohmann::json::array();
  std::vector<int> bev_thresholds(n, 0);
  bool bev_everywhere = options.bev;
  for (std::size_t k = 0; k < n; ++k) {
    Loaded& m = members[k];
    std::cerr << "ensemble: scoring " << m.spec.name << "\n";
    Subset subset{m.dataset.samples.get(), {}};
    for (const std::string& id : ids) subset.indices.push_back(m.scored_sample.at(id));
    FrameScoring scoring;
    scoring.dataset_root = root;
    scoring.bev = options.bev;
    scoring.batch = m.run.train.batch;
    scoring.truth = &truth;
    scoring.maps = &maps[k];
    const FrameScores scores = score_frames(*m.model, subset, scoring);
    merge.thresholds[k] = scores.perspective.metrics(eval::RoadEvaluator::kAll).threshold_byte;
    if (!scores.bev.empty()) bev_thresholds[k] = scores.bev.metrics(eval::RoadEvaluator::kAll).threshold_byte;
    bev_everywhere &= !scores.bev.empty();
    nlohmann::json row;
    row["name"] = m.spec.name;
    row["checkpoint"] = m.spec.checkpoint;
    row["inputs"] = inputs_text(m.run.data.inputs);
    row["topology"] = m.run.model.topology;
    row["val_maxf"] = m.val_maxf;
    if (merge.method == eval::MergeMethod::Weighted) row["weight"] = merge.weights[k];
    row["threshold_byte"] = merge.thresholds[k];
    if (!scores.bev.empty()) row["bev_threshold_byte"] = bev_thresholds[k];
    row["scores"] = scores_to_json(scores);
    report["members"].push_back(row);
  }
  if (options.bev && !bev_everywhere)
    throw std::runtime_error(data::KittiLayout(root, "training").calib_path(ids.front()) +
                             ": no Tr_cam_to_road in this frame's calib (nor in any scored frame's): --bev "
                             "needs it for the bird's-eye view; leave --bev out to merge in perspective only");
  if (!eval::merge_uses_thresholds(merge.method)) merge.thresholds.clear();
  eval::MergeOptions bev_merge = merge;
  if (eval::merge_uses_thresholds(merge.method)) bev_merge.thresholds = bev_thresholds;

  // Pass 2: the merged map of each frame, in parallel; per-frame evaluators merged in order.
  const data::KittiLayout layout(root, "training");
  if (options.write_maps) {
    fs::create_directories(out_dir);
    if (options.bev && bev_everywhere) fs::create_directories(fs::path(out_dir) / "bev");
  }
  const bool confidence = merge.method == eval::MergeMethod::Confidence;
  std::vector<FrameScores> parts(ids.size());
  std::vector<eval::ConfidenceIndices> indices(ids.size()), bev_indices(ids.size());
  std::vector<std::string> errors(ids.size());
#pragma omp parallel for schedule(dynamic) num_threads(nn::num_threads())
  for (std::size_t f = 0; f < ids.size(); ++f) {
    try {
      const std::string& id = ids[f];
      const FrameTruth& t = truth.at(id);
      const std::string& category = categories[f];
      std::vector<cv::Mat> frame_maps;
      for (std::size_t k = 0; k < n; ++k) frame_maps.push_back(maps[k][f]);
      const cv::Mat merged = eval::merge_maps(frame_maps, merge, id);
      const cv::Mat bytes = eval::quantise_probability(merged, id);
      parts[f].perspective.add(bytes, t.road, t.valid, category, id);
      if (confidence) indices[f] = eval::confidence_indices(merged);
      if (options.write_maps) eval::write_png_atomic(out_dir + "/" + data::road_result_name(id) + ".png", bytes);
      if (options.bev && bev_everywhere && t.has_bev) {
        std::vector<cv::Mat> bev_maps;
        for (const cv::Mat& m : frame_maps) bev_maps.push_back(t.bev->to_bev(m, id));
        const cv::Mat bev_merged = eval::merge_maps(bev_maps, bev_merge, id + " (BEV)");
        const cv::Mat bev_bytes = eval::quantise_probability(bev_merged, id + " (BEV)");
        parts[f].bev.add(bev_bytes, t.bev_road, t.bev_valid, category, id + " (BEV)");
        if (confidence) bev_indices[f] = eval::confidence_indices(bev_merged);
        if (options.write_maps)
          eval::write_png_atomic(out_dir + "/bev/" + data::road_result_name(id) + ".png", bev_bytes);
      }
    } catch (const std::exception& e) {
      errors[f] = e.what();
    }
  }
  for (const std::string& e : errors)
    if (!e.empty()) throw std::runtime_error(e);  // the first failing frame, whatever the threads did
  FrameScores ensemble;
  for (const FrameScores& p : parts) {
    ensemble.perspective.merge(p.perspective);
    ensemble.bev.merge(p.bev);
  }

  nlohmann::json e;
  e["scores"] = scores_to_json(ensemble);
  if (confidence) {
    auto summary = [&](const std::vector<eval::ConfidenceIndices>& v, const std::string& view) {
      nlohmann::json per_frame = nlohmann::json::object();
      double i1 = 0, i2 = 0;
      int counted = 0;
      for (std::size_t f = 0; f < ids.size(); ++f) {
        per_frame[ids[f]] = {{"i1", v[f].i1}, {"i2", v[f].i2}, {"support", v[f].support}};
        if (v[f].support > 0) {
          i1 += v[f].i1;
          i2 += v[f].i2;
          ++counted;
        }
      }
      e["indices"][view] = {{"mean_i1", counted ? i1 / counted : 0.0},
                            {"mean_i2", counted ? i2 / counted : 0.0},
                            {"frames", per_frame}};
    };
    summary(indices, "perspective");
    if (!ensemble.bev.empty()) summary(bev_indices, "bev");
    e["kernel_size"] = merge.kernel_size;
    e["alpha"] = merge.alpha;
    e["level"] = eval::confidence_level(merge.kernel_size, merge.alpha);
  }
  report["ensemble"] = e;
  report["mean_of_members"] = mean_of_members(report["members"]);

  fs::create_directories(out_dir);
  nn::write_file_atomic(out_dir + "/ensemble.json", report.dump(2) + "\n");
  nn::write_file_atomic(out_dir + "/ensemble.csv", ensemble_csv(report));
  nn::write_file_atomic(out_dir + "/ensemble.md", ensemble_markdown(report));
  eval::write_report_html(out_dir, eval::ReportKind::ensemble);
  return report;
}

namespace {

// (label, scores) rows: the ensemble, each member, then the members' mean.
std::vector<std::pair<std::string, const nlohmann::json*>> report_rows(const nlohmann::json& report) {
  std::vector<std::pair<std::string, const nlohmann::json*>> rows;
  rows.push_back({"ensemble (" + report.at("method").get<std::string>() + ")", &report.at("ensemble").at("scores")});
  for (const auto& m : report.at("members")) rows.push_back({m.at("name").get<std::string>(), &m.at("scores")});
  rows.push_back({"mean of members", &report.at("mean_of_members")});
  return rows;
}

}  // namespace

std::string ensemble_markdown(const nlohmann::json& report) {
  std::ostringstream md;
  const std::size_t members = report.at("members").size();
  md << "# Ensemble\n\n" << members << " members merged by `" << report.at("method").get<std::string>()
     << "` on " << report.at("frames").size() << " "
     << (report.value("split", std::string("test")) == "val" ? "validation" : "test")
     << " frames. In %, the KITTI devkit's metrics at each row's MaxF threshold; \"mean of "
        "members\" averages the member rows (for the folds of a cv run: the mean of folds).\n\n";
  md << "| member | inputs | topology | val MaxF | threshold |"
     << (report.at("members").front().contains("weight") ? " weight |" : "") << "\n|---|---|---|---:|---:|"
     << (report.at("members").front().contains("weight") ? "---:|" : "") << "\n";
  for (const auto& m : report.at("members")) {
    md << "| " << m.at("name").get<std::string>() << " | " << m.at("inputs").get<std::string>() << " | "
       << m.at("topology").get<std::string>() << " | "
       << (m.at("val_maxf").get<double>() > 0 ? percent(m.at("val_maxf")) : std::string("-")) << " | "
       << m.at("threshold_byte").get<int>() << "/255 |";
    if (m.contains("weight")) {
      char buf[32];
      std::snprintf(buf, sizeof buf, " %.4f |", m.at("weight").get<double>());
      md << buf;
    }
    md << "\n";
  }
  const auto rows = report_rows(report);
  for (const char* view : {"perspective", "bev"}) {
    if (!report.at("ensemble").at("scores").contains(view)) continue;
    const std::string title = std::string(view) == "bev" ? "bird's-eye view" : "perspective view";
    std::vector<std::string> categories;
    for (const auto& [c, v] : report.at("ensemble").at("scores").at(view).items()) categories.push_back(c);
    if (categories.empty()) continue;
    categories = eval::ordered_categories(categories);
    // "all" first: the headline table.
    std::rotate(categories.begin(), categories.end() - 1, categories.end());
    for (const std::string& category : categories) {
      md << "\n## " << category << ", " << title << "\n\n| | PRE | REC | MaxF | AP | IoU |\n|---|---:|---:|---:|---:|---:|\n";
      for (const auto& [label, scores] : rows) {
        if (!scores->contains(view) || !scores->at(view).contains(category)) continue;
        const nlohmann::json& s = scores->at(view).at(category);
        md << "| " << label << " | " << percent(s.at("precision")) << " | " << percent(s.at("recall")) << " | "
           << percent(s.at("maxf")) << " | " << percent(s.at("ap")) << " | " << percent(s.at("iou")) << " |\n";
      }
    }
  }
  if (report.at("ensemble").contains("indices")) {
    const nlohmann::json& e = report.at("ensemble");
    char buf[256];
    std::snprintf(buf, sizeof buf,
                  "\n## Confidence indices (kernel_size %d, alpha %g, L_C %.4f)\n\n| view | mean I1 | mean I2 |\n|---|---:|---:|\n",
                  e.at("kernel_size").get<int>(), e.at("alpha").get<double>(), e.at("level").get<double>());
    md << buf;
    for (const auto& [view, idx] : e.at("indices").items()) {
      std::snprintf(buf, sizeof buf, "| %s | %.4f | %.4f |\n", view.c_str(), idx.at("mean_i1").get<double>(),
                    idx.at("mean_i2").get<double>());
      md << buf;
    }
  }
  return md.str();
}

std::string ensemble_csv(const nlohmann::json& report) {
  std::ostringstream csv;
  csv << "view,category,row,precision,recall,maxf,ap,iou\n";
  char buf[512];
  for (const auto& [label, scores] : report_rows(report))
    for (const auto& [view, categories] : scores->items())
      for (const auto& [category, s] : categories.items()) {
        std::snprintf(buf, sizeof buf, "%s,%s,\"%s\",%.6f,%.6f,%.6f,%.6f,%.6f\n", view.c_str(), category.c_str(),
                      label.c_str(), s.at("precision").get<double>(), s.at("recall").get<double>(),
                      s.at("maxf").get<double>(), s.at("ap").get<double>(), s.at("iou").get<double>());
        csv << buf;
      }
  return csv.str();
}

}  // namespace roadfuse::train
