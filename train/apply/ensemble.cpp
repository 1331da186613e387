// `roadfuse ensemble` (train/apply/ensemble.h).
#include "train/apply/ensemble.h"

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
#include "eval/ensemble_report.h"
#include "eval/pictures.h"
#include "eval/report_html.h"
#include "eval/report.h"
#include "nn/atomic_file.h"
#include "nn/threads.h"
#include "train/core/checkpoint_io.h"
#include "train/core/config.h"
#include "train/core/outputs.h"
#include "train/apply/evaluate.h"
#include "train/apply/models.h"
#include "train/runs/runs.h"

namespace roadfuse::train {
namespace fs = std::filesystem;
namespace {

// A member with the frames it is scored on.
struct Loaded {
  LoadedModel loaded;
  Dataset dataset;
  std::map<std::string, int64_t> scored_sample;  // frame id -> its sample in the scored split
  std::vector<std::string> scored_ids;           // in the member's order
};

Loaded load_member(const ModelSpec& spec, const EnsembleOptions& options) {
  Loaded m;
  m.loaded = load_model(spec, options.overrides);
  m.dataset = open_dataset(m.loaded.run.data);
  const int fold = m.loaded.state.fold;  // -1: the plain train/val split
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

}  // namespace

std::vector<double> validation_weights(const std::vector<const LoadedModel*>& models) {
  std::vector<double> weights;
  for (const LoadedModel* m : models) {
    if (!(m->state.best_val_maxf > 0))
      throw std::runtime_error(m->spec.checkpoint + ": holds no validation MaxF to weight it by "
                               "(give the weights: --weights W1,W2,...)");
    weights.push_back(m->state.best_val_maxf);
  }
  return weights;
}

nlohmann::json run_ensemble(const std::vector<ModelSpec>& specs, const EnsembleOptions& options,
                            const std::string& out_dir) {
  if (specs.empty()) throw std::runtime_error("ensemble: no member to merge");
  std::vector<Loaded> members;
  for (const ModelSpec& spec : specs) members.push_back(load_member(spec, options));
  const std::size_t n = members.size();

  // Weights: given, or each member's validation MaxF.
  eval::MergeOptions merge = options.merge;
  if (merge.method == eval::MergeMethod::Weighted && merge.weights.empty()) {
    std::vector<const LoadedModel*> loaded;
    for (const Loaded& m : members) loaded.push_back(&m.loaded);
    merge.weights = validation_weights(loaded);
  }
  if (merge.method != eval::MergeMethod::Weighted) merge.weights.clear();
  merge.thresholds.assign(n, 0);  // set below from the members' scores
  eval::check_merge_options(merge, n);

  // The frames: in every member's test split, from one dataset root.
  const std::string root = members.front().dataset.root;
  for (const Loaded& m : members)
    if (normal_root(m.dataset.root) != normal_root(root))
      throw std::runtime_error("ensemble: " + m.loaded.spec.checkpoint + ": data.root is " + m.dataset.root + ", " +
                               members.front().loaded.spec.checkpoint + "'s is " + root +
                               " (members are scored on the same frames: --set data.root=DIR)");
  check_output_folder(out_dir, "--out", "ensemble", {root}, options.force);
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
      std::cerr << "ensemble: " << m.loaded.spec.name << ": " << m.scored_ids.size() << " " << options.split << " frames, " << ids.size()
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
    std::cerr << "ensemble: scoring " << m.loaded.spec.name << "\n";
    Subset subset{m.dataset.samples.get(), {}};
    for (const std::string& id : ids) subset.indices.push_back(m.scored_sample.at(id));
    FrameScoring scoring;
    scoring.dataset_root = root;
    scoring.bev = options.bev;
    scoring.view = m.loaded.run.data.view;
    scoring.batch = m.loaded.run.train.batch;
    scoring.truth = &truth;
    scoring.maps = &maps[k];
    const FrameScores scores = score_frames(*m.loaded.model, subset, scoring);
    merge.thresholds[k] = scores.perspective.metrics(eval::RoadEvaluator::kAll).threshold_byte;
    if (!scores.bev.empty()) bev_thresholds[k] = scores.bev.metrics(eval::RoadEvaluator::kAll).threshold_byte;
    bev_everywhere &= !scores.bev.empty();
    nlohmann::json row;
    row["name"] = m.loaded.spec.name;
    row["checkpoint"] = m.loaded.spec.checkpoint;
    row["inputs"] = inputs_text(m.loaded.run.data.inputs);
    row["topology"] = m.loaded.run.model.topology;
    row["val_maxf"] = m.loaded.state.best_val_maxf;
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
    mark_output_folder(out_dir, "--out", "ensemble");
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
  report["mean_of_members"] = eval::mean_of_members(report["members"]);

  mark_output_folder(out_dir, "--out", "ensemble");
  nn::write_file_atomic(out_dir + "/ensemble.json", report.dump(2) + "\n");
  nn::write_file_atomic(out_dir + "/ensemble.csv", eval::ensemble_csv(report));
  nn::write_file_atomic(out_dir + "/ensemble.md", eval::ensemble_markdown(report));
  eval::write_report_html(out_dir, eval::ReportKind::ensemble);
  return report;
}

}  // namespace roadfuse::train
