#include "train/apply/evaluate.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>

#include "data/calib.h"
#include "data/kitti.h"
#include "eval/bev.h"
#include "eval/pictures.h"
#include "eval/report.h"
#include "nn/atomic_file.h"
#include "nn/threads.h"
#include "train/core/trainer.h"

namespace roadfuse::train {

nlohmann::json scores_to_json(const FrameScores& scores) {
  nlohmann::json out = nlohmann::json::object();
  auto section = [](const eval::RoadEvaluator& e) {
    nlohmann::json s = nlohmann::json::object();
    for (const std::string& c : e.categories()) s[c] = eval::metrics_to_json(e.metrics(c));
    return s;
  };
  out["perspective"] = section(scores.perspective);
  if (!scores.bev.empty()) out["bev"] = section(scores.bev);
  return out;
}

namespace {

// The subset positions of the picture frames: `count` of them, taken in turn from each category
// (KITTI order), each category's frames in subset order, so every category is shown.
std::vector<bool> picture_frames(const Subset& subset, int count) {
  std::map<std::string, std::vector<std::size_t>> by_category;
  for (std::size_t i = 0; i < subset.indices.size(); ++i)
    by_category[subset.set->category(subset.indices[i])].push_back(i);
  std::vector<std::string> names;
  for (const auto& entry : by_category) names.push_back(entry.first);
  names = eval::ordered_categories(names);
  std::vector<bool> chosen(subset.indices.size(), false);
  for (std::size_t round = 0; count > 0; ++round) {
    bool any = false;
    for (const std::string& name : names) {
      const std::vector<std::size_t>& frames = by_category[name];
      if (round >= frames.size() || count == 0) continue;
      chosen[frames[round]] = true;
      --count;
      any = true;
    }
    if (!any) break;
  }
  return chosen;
}

// Each category's PR curve from its first real point (eval::real_curve_points) and its MaxF
// point, for the report page (eval/report_html.h).
nlohmann::json curves_to_json(const eval::RoadEvaluator& evaluator) {
  auto rounded = [](double v) { return std::round(v * 1e6) / 1e6; };
  nlohmann::json out = nlohmann::json::object();
  for (const std::string& c : evaluator.categories()) {
    const eval::PrCurve curve = evaluator.curve(c);
    const eval::RoadMetrics m = evaluator.metrics(c);
    nlohmann::json recall = nlohmann::json::array(), precision = nlohmann::json::array();
    for (int k : eval::real_curve_points(curve)) {
      recall.push_back(rounded(curve.recall[static_cast<std::size_t>(k)]));
      precision.push_back(rounded(curve.precision[static_cast<std::size_t>(k)]));
    }
    out[c] = {{"recall", recall},
              {"precision", precision},
              {"maxf", rounded(m.maxf)},
              {"maxf_recall", rounded(curve.recall[static_cast<std::size_t>(m.threshold_byte)])},
              {"maxf_precision", rounded(curve.precision[static_cast<std::size_t>(m.threshold_byte)])}};
  }
  return out;
}

}  // namespace

FrameScores score_frames(fusion::FusionModel& model, const Subset& subset,
                         const FrameScoring& options) {
  const data::KittiLayout layout(options.dataset_root, "training");
  const bool bev_model = options.view == "bev";
  const bool bev = options.bev || bev_model;
  FrameScores scores;
  const std::vector<bool> pictured =
      options.pictures_dir.empty() ? std::vector<bool>(subset.indices.size(), false)
                                   : picture_frames(subset, options.pictures);
  struct KeptFrame {
    std::string id;
    cv::Mat bytes, road, valid;
    std::vector<cv::Mat> gates;  // attention topology: the spatial gate per stream
  };
  std::vector<KeptFrame> kept;
  const int threads = nn::num_threads();
  if (options.maps) options.maps->assign(static_cast<std::size_t>(subset.size()), cv::Mat());
  if (options.frames) options.frames->clear();
  for (int64_t begin = 0; begin < subset.size(); begin += options.batch) {
    const int64_t end = std::min<int64_t>(begin + options.batch, subset.size());
    const std::vector<cv::Mat> probs = predict_subset(model, subset, begin, end);
    const std::size_t n = static_cast<std::size_t>(end - begin);
    // Sequentially first: the cache is a map, and one frame id may come twice.
    std::vector<std::string> ids(n), categories(n);
    std::vector<FrameTruth> local(n);
    std::vector<FrameTruth*> truths(n);
    std::vector<std::pair<FrameTruth*, std::string>> to_load;
    for (std::size_t j = 0; j < n; ++j) {
      const int64_t sample = subset.indices[static_cast<std::size_t>(begin) + j];
      ids[j] = subset.set->source_id(sample);
      categories[j] = subset.set->category(sample);
      truths[j] = options.truth ? &(*options.truth)[ids[j]] : &local[j];
      const bool missing = truths[j]->road.empty() || (bev && !truths[j]->bev_looked_up) ||
                           (bev_model && !truths[j]->has_bev);
      const bool listed = std::any_of(to_load.begin(), to_load.end(),
                                      [&](const auto& t) { return t.first == truths[j]; });
      if (missing && !listed) to_load.emplace_back(truths[j], ids[j]);
    }
    // Then the frames of the batch in parallel, each into its own evaluators; the histograms are
    // integer sums, so merging them in frame order gives the same numbers at any thread count.
    std::vector<FrameScores> parts(n);
    std::vector<cv::Mat> bytes(n);
    std::vector<std::string> errors(n);
    std::vector<std::string> load_errors(to_load.size());
#pragma omp parallel num_threads(threads)
    {
#pragma omp for schedule(dynamic)
      for (std::size_t t = 0; t < to_load.size(); ++t) {
        try {
          eval::load_frame_truth(*to_load[t].first, layout, to_load[t].second, bev, bev_model);
        } catch (const std::exception& e) {
          load_errors[t] = e.what();
        }
      }
#pragma omp for schedule(dynamic)
      for (std::size_t j = 0; j < n; ++j) {
        try {
          const FrameTruth& truth = *truths[j];
          if (truth.road.empty()) continue;  // its load failed: reported below
          if (bev_model) {
            if (!truth.has_bev)
              throw std::runtime_error(layout.calib_path(ids[j]) +
                                       ": key 'Tr_cam_to_road': missing, needed for the bird's-eye view");
            const cv::Mat bev_bytes = eval::devkit_bytes(probs[j], cv::Size(truth.bev->cols(), truth.bev->rows()), ids[j]);
            bytes[j] = truth.bev->to_perspective(bev_bytes, ids[j]);
            parts[j].perspective.add(bytes[j], truth.road, truth.valid, categories[j], layout.gt_path(ids[j]));
            parts[j].bev.add(bev_bytes, truth.bev_road, truth.bev_valid, categories[j], ids[j] + " (BEV)");
            continue;
          }
          bytes[j] = eval::devkit_bytes(probs[j], truth.road.size(), ids[j]);
          parts[j].perspective.add(bytes[j], truth.road, truth.valid, categories[j], layout.gt_path(ids[j]));
          if (options.bev && truth.has_bev)
            parts[j].bev.add(truth.bev->to_bev(bytes[j], ids[j]), truth.bev_road, truth.bev_valid,
                             categories[j], ids[j] + " (BEV)");
        } catch (const std::exception& e) {
          errors[j] = e.what();
        }
      }
    }
    for (const std::string& e : load_errors)
      if (!e.empty()) throw std::runtime_error(e);  // the first failing frame, whatever the threads did
    for (const std::string& e : errors)
      if (!e.empty()) throw std::runtime_error(e);
    for (std::size_t j = 0; j < n; ++j) {
      if (options.maps) (*options.maps)[static_cast<std::size_t>(begin) + j] = bytes[j];
      if (options.frames) {
        eval::FrameCounts counts{ids[j], categories[j], parts[j].perspective.histogram(eval::RoadEvaluator::kAll), {}};
        if (!parts[j].bev.empty()) counts.bev = parts[j].bev.histogram(eval::RoadEvaluator::kAll);
        options.frames->push_back(std::move(counts));
      }
      scores.perspective.merge(parts[j].perspective);
      scores.bev.merge(parts[j].bev);
      if (pictured[static_cast<std::size_t>(begin) + j]) {
        kept.push_back({ids[j], bytes[j], truths[j]->road, truths[j]->valid,
                        spatial_gates(model, subset, begin + static_cast<int64_t>(j))});
      }
    }
  }
  // Overlays use the pooled MaxF threshold, known only once every frame is in.
  if (!kept.empty() && !scores.perspective.empty()) {
    const eval::RoadMetrics all = scores.perspective.metrics(eval::RoadEvaluator::kAll);
    std::filesystem::create_directories(options.pictures_dir);
    std::vector<std::string> streams;
    for (const auto& sp : model.plan().streams) streams.push_back(sp.name);
    for (const KeptFrame& f : kept) {
      const cv::Mat image = data::read_image(layout.image_path(f.id));
      eval::write_png_atomic(options.pictures_dir + "/" + f.id + "_overlay.png",
                             eval::with_outcome_key(eval::overlay_outcome(
                                 image, f.bytes, f.road, f.valid, all.threshold_byte, 0.5, f.id)));
      if (!f.gates.empty())
        eval::write_png_atomic(options.pictures_dir + "/" + f.id + "_gates.png",
                               eval::gate_picture(image, f.gates, streams));
    }
    const std::string named = options.title.empty() ? "test set" : options.title + ", test set";
    eval::write_png_atomic(options.pictures_dir + "/pr_curve.png",
                           eval::pr_curve_image(eval::pr_series_by_category(scores.perspective),
                                                named + ", perspective view"));
    nlohmann::json curves = {{"perspective", curves_to_json(scores.perspective)}};
    if (!scores.bev.empty()) {
      eval::write_png_atomic(options.pictures_dir + "/pr_curve_bev.png",
                             eval::pr_curve_image(eval::pr_series_by_category(scores.bev),
                                                  named + ", bird's-eye view"));
      curves["bev"] = curves_to_json(scores.bev);
    }
    nn::write_file_atomic(options.pictures_dir + "/pr_curves.json", curves.dump() + "\n");
  }
  return scores;
}

}  // namespace roadfuse::train
