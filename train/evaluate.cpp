#include "train/evaluate.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <filesystem>

#include "data/calib.h"
#include "data/kitti.h"
#include "eval/bev.h"
#include "eval/pictures.h"
#include "eval/report.h"
#include "train/trainer.h"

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

FrameScores score_frames(fusion::FusionModel& model, const Subset& subset,
                         const FrameScoring& options) {
  const data::KittiLayout layout(options.dataset_root, "training");
  FrameScores scores;
  int pictures_left = options.pictures;
  struct KeptFrame {
    std::string id;
    cv::Mat bytes, road, valid;
  };
  std::vector<KeptFrame> kept;
  for (int64_t begin = 0; begin < subset.size(); begin += options.batch) {
    const int64_t end = std::min<int64_t>(begin + options.batch, subset.size());
    const std::vector<cv::Mat> probs = predict_subset(model, subset, begin, end);
    for (int64_t i = begin; i < end; ++i) {
      const int64_t sample = subset.indices[static_cast<std::size_t>(i)];
      const std::string id = subset.set->source_id(sample);
      const std::string category = subset.set->category(sample);
      cv::Mat road, valid;
      data::read_road_gt(layout.gt_path(id), road, valid);
      cv::Mat full;
      cv::resize(probs[static_cast<std::size_t>(i - begin)], full, road.size(), 0, 0,
                 cv::INTER_LINEAR);
      const cv::Mat bytes = eval::quantise_probability(cv::min(cv::max(full, 0.0), 1.0), id);
      scores.perspective.add(bytes, road, valid, category, layout.gt_path(id));
      if (options.bev) {
        const data::Calib calib = data::read_calib(layout.calib_path(id));
        if (calib.Tr_cam_to_road) {
          const eval::BevTransform bev(calib, road.cols, road.rows, layout.calib_path(id));
          eval::add_in_bev(scores.bev, bev, bytes, road, valid, category, id);
        }
      }
      if (pictures_left > 0 && !options.pictures_dir.empty()) {
        --pictures_left;
        kept.push_back({id, bytes, road, valid});
      }
    }
  }
  // Overlays use the pooled MaxF threshold, known only once every frame is in.
  if (!kept.empty() && !scores.perspective.empty()) {
    const eval::RoadMetrics all = scores.perspective.metrics(eval::RoadEvaluator::kAll);
    std::filesystem::create_directories(options.pictures_dir);
    for (const KeptFrame& f : kept)
      eval::write_png_atomic(options.pictures_dir + "/" + f.id + "_overlay.png",
                             eval::overlay_outcome(data::read_image(layout.image_path(f.id)),
                                                   f.bytes, f.road, f.valid, all.threshold_byte,
                                                   0.5, f.id));
    eval::write_png_atomic(options.pictures_dir + "/pr_curve.png",
                           eval::pr_curve_image(eval::pr_series_by_category(scores.perspective),
                                                "test set, perspective view"));
  }
  return scores;
}

}  // namespace roadfuse::train
