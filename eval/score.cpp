#include "eval/score.h"

#include <omp.h>
#include <opencv2/imgcodecs.hpp>

#include <cstdio>
#include <filesystem>
#include <optional>
#include <regex>
#include <sstream>
#include <stdexcept>

#include "data/calib.h"
#include "data/kitti.h"
#include "eval/bev.h"
#include "eval/frame_truth.h"
#include "eval/report.h"
#include "nn/threads.h"

namespace roadfuse::eval {

namespace fs = std::filesystem;

namespace {

struct GtFile {
  std::string id;        // um_000000
  std::string category;  // um
  std::string name;      // um_road_000000.png
};

std::vector<GtFile> list_ground_truth(const std::string& gt_dir, const std::string& target) {
  static const std::regex road_pattern(R"(([a-z]+)_road_([0-9]+)\.png)");
  static const std::regex lane_pattern(R"((um)_lane_([0-9]+)\.png)");
  const bool lane = target == "lane";
  const std::regex& pattern = lane ? lane_pattern : road_pattern;
  std::vector<GtFile> files;
  for (const auto& entry : fs::directory_iterator(gt_dir)) {
    const std::string name = entry.path().filename().string();
    std::smatch m;
    if (!std::regex_match(name, m, pattern)) continue;
    files.push_back({m[1].str() + "_" + m[2].str(), lane ? std::string(data::kLaneCategory) : m[1].str(), name});
  }
  std::sort(files.begin(), files.end(), [](const GtFile& a, const GtFile& b) { return a.id < b.id; });
  if (files.empty())
    throw std::runtime_error(gt_dir + ": no ground truth: expected files " +
                             (lane ? "um_lane_<NNNNNN>.png (--target lane)" : "<cat>_road_<NNNNNN>.png"));
  return files;
}

std::string describe_type(const cv::Mat& image) {
  const int depth = image.depth();
  const std::string bits = depth == CV_8U    ? "8-bit"
                           : depth == CV_8S  ? "8-bit signed"
                           : depth == CV_16U ? "16-bit"
                           : depth == CV_16S ? "16-bit signed"
                           : depth == CV_32S ? "32-bit integer"
                           : depth == CV_32F ? "32-bit float"
                           : depth == CV_64F ? "64-bit float"
                                             : "OpenCV depth " + std::to_string(depth);
  return bits + " with " + std::to_string(image.channels()) + " channel(s)";
}

}  // namespace

cv::Mat read_prediction(const std::string& path) {
  cv::Mat image;
  try {
    image = cv::imread(path, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw std::runtime_error(path + ": cannot read the prediction as a PNG image: " + e.what());
  }
  if (image.empty()) throw std::runtime_error(path + ": cannot read the prediction as a PNG image");
  if (image.type() == CV_8UC1) return image;
  if (image.type() == CV_16UC1) {
    double max_value = 0;
    cv::minMaxLoc(image, nullptr, &max_value);
    if (max_value >= 1 && max_value <= 255)
      throw std::runtime_error(
          path + ": 16-bit prediction whose largest value is " + std::to_string(int(max_value)) +
          ": that looks like 0-255 probabilities in a 16-bit PNG, which would score as almost "
          "0; expected 16-bit probabilities scaled by 65535 (or an 8-bit PNG scaled by 255)");
    // p = v/65535 >= k/255 exactly when v >= 257k (65535 = 255 * 257): the byte is v / 257.
    cv::Mat bytes(image.size(), CV_8U);
    for (int y = 0; y < image.rows; ++y) {
      const uint16_t* in = image.ptr<uint16_t>(y);
      uint8_t* out = bytes.ptr<uint8_t>(y);
      for (int x = 0; x < image.cols; ++x) out[x] = static_cast<uint8_t>(in[x] / 257);
    }
    return bytes;
  }
  throw std::runtime_error(path + ": prediction is " + describe_type(image) +
                           "; expected one grey channel: 8-bit (probability = value/255, as the "
                           "devkit) or 16-bit (probability = value/65535)");
}

ScoreResult score_directory(const ScoreOptions& options) {
  const data::KittiLayout layout(options.kitti_dir, "training", options.target);
  const std::string gt_dir = layout.split_dir() + "/gt_image_2";
  if (!fs::is_directory(gt_dir))
    throw std::runtime_error(gt_dir + ": ground-truth folder not found (the KITTI road layout "
                             "has training/gt_image_2; see data_road.zip on the KITTI site)");
  if (!fs::is_directory(options.pred_dir))
    throw std::runtime_error(options.pred_dir + ": prediction folder not found");
  const std::vector<GtFile> files = list_ground_truth(gt_dir, options.target);
  // Fail on the first missing prediction before reading anything.
  for (const auto& f : files) {
    const std::string pred = options.pred_dir + "/" + f.name;
    if (!fs::is_regular_file(pred))
      throw std::runtime_error(pred + ": missing prediction for ground truth " + gt_dir + "/" +
                               f.name + " (expected an 8- or 16-bit grey probability PNG of the same name)");
  }

  const int n = static_cast<int>(files.size());
  const int threads = std::max(1, std::min(nn::num_threads(), n));
  std::vector<RoadEvaluator> perspective(threads), bev(threads);
  std::vector<std::optional<std::string>> errors(n);
#pragma omp parallel for num_threads(threads) schedule(dynamic, 1)
  for (int i = 0; i < n; ++i) {
    const int t = omp_get_thread_num();
    const GtFile& f = files[i];
    try {
      FrameTruth truth;
      load_frame_truth(truth, layout, f.id, options.pred_in_bev || options.bev, /*require_bev=*/true);
      const std::string pred_path = options.pred_dir + "/" + f.name;
      const cv::Mat prob = read_prediction(pred_path);
      if (options.pred_in_bev) {
        if (prob.rows != truth.bev->rows() || prob.cols != truth.bev->cols())
          throw std::runtime_error(pred_path + ": BEV prediction is " + std::to_string(prob.cols) + "x" +
                                   std::to_string(prob.rows) + " but the devkit's BEV grid is " +
                                   std::to_string(truth.bev->cols()) + "x" + std::to_string(truth.bev->rows()));
        bev[t].add(prob, truth.bev_road, truth.bev_valid, f.category, pred_path);
        continue;
      }
      if (prob.size() != truth.road.size())
        throw std::runtime_error(pred_path + ": prediction is " + std::to_string(prob.cols) + "x" +
                                 std::to_string(prob.rows) + " but the ground truth is " +
                                 std::to_string(truth.road.cols) + "x" + std::to_string(truth.road.rows));
      perspective[t].add(prob, truth.road, truth.valid, f.category, pred_path);
      if (options.bev)
        bev[t].add(truth.bev->to_bev(prob, pred_path), truth.bev_road, truth.bev_valid, f.category,
                   pred_path + " (BEV)");
    } catch (const std::exception& e) {
      errors[i] = e.what();
    }
  }
  for (const auto& e : errors)
    if (e) throw std::runtime_error(*e);  // the first failing frame, whatever the threads did

  ScoreResult result;
  for (const auto& f : files) result.frame_ids.push_back(f.id);
  for (int t = 0; t < threads; ++t) {
    result.perspective.merge(perspective[t]);
    result.bev.merge(bev[t]);
  }
  return result;
}

std::string metrics_table(const RoadEvaluator& evaluator) {
  std::ostringstream out;
  char line[256];
  std::snprintf(line, sizeof line, "%-9s %8s %8s %8s %8s %8s %8s %8s %9s %7s\n", "category",
                "MaxF", "AP", "PRE", "REC", "FPR", "FNR", "IoU", "threshold", "frames");
  out << line;
  for (const auto& name : evaluator.categories()) {
    const RoadMetrics m = evaluator.metrics(name);
    std::snprintf(line, sizeof line, "%-9s %8.2f %8.2f %8.2f %8.2f %8.2f %8.2f %8.2f %9.4f %7lld\n",
                  name.c_str(), m.maxf * 100, m.ap * 100, m.precision * 100, m.recall * 100,
                  m.fpr * 100, m.fnr * 100, m.iou * 100, m.threshold,
                  static_cast<long long>(m.frames));
    out << line;
  }
  return out.str();
}

nlohmann::json score_json(const ScoreResult& result) {
  nlohmann::json j;
  j["frames"] = result.frame_ids;
  if (!result.perspective.empty()) j["perspective"] = category_metrics_to_json(result.perspective.all_metrics());
  if (!result.bev.empty()) j["bev"] = category_metrics_to_json(result.bev.all_metrics());
  return j;
}

}  // namespace roadfuse::eval
