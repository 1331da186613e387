#include "train/runs.h"

#include <filesystem>
#include <iostream>

#include "data/cache.h"
#include "data/hash.h"
#include "eval/report.h"
#include "train/config.h"
#include "nn/atomic_file.h"
#include "train/checkpoint_io.h"
#include "train/evaluate.h"
#include "train/interrupt.h"

namespace roadfuse::train {

namespace fs = std::filesystem;

namespace {

nlohmann::json read_json(const std::string& path) {
  try {
    return nlohmann::json::parse(nn::read_file(path));
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(path + ": " + e.what());
  }
}

void write_json(const std::string& path, const nlohmann::json& j) {
  nn::write_file_atomic(path, j.dump(2) + "\n");
}

// The cache as the trainer's sample set.
class CacheSamples : public SampleSet {
 public:
  explicit CacheSamples(data::CacheView cache, bool online)
      : cache_(std::move(cache)), online_(online) {}
  int64_t size() const override { return cache_.size(); }
  int channels() const override { return cache_.channels(); }
  int height() const override { return cache_.height(); }
  int width() const override { return cache_.width(); }
  void copy(int64_t i, int epoch, float* input, float* road, float* valid) const override {
    const int k = static_cast<int>(i);
    const std::size_t plane = static_cast<std::size_t>(height()) * static_cast<std::size_t>(width());
    const std::size_t planes = plane * static_cast<std::size_t>(channels());
    if (online_ && epoch >= 0) {
      const data::Sample s = cache_.augmented(k, data::seed_from_key("online/" + std::to_string(epoch)));
      std::copy_n(s.input.data(), planes, input);
      for (std::size_t p = 0; p < plane; ++p) {
        road[p] = s.road[p];
        valid[p] = s.valid[p];
      }
      return;
    }
    std::copy_n(cache_.input(k), planes, input);
    const uint8_t* r = cache_.road(k);
    const uint8_t* v = cache_.valid(k);
    for (std::size_t p = 0; p < plane; ++p) {
      road[p] = r[p];
      valid[p] = v[p];
    }
  }
  std::string source_id(int64_t i) const override { return cache_.info(static_cast<int>(i)).source; }
  std::string category(int64_t i) const override { return cache_.info(static_cast<int>(i)).category; }

 private:
  data::CacheView cache_;
  bool online_;
};

std::vector<int64_t> widen(const std::vector<int>& v) { return {v.begin(), v.end()}; }

}  // namespace

Dataset open_dataset(const data::DataOptions& options) {
  data::CacheView cache = data::prepare(options);
  Dataset d;
  d.root = options.root;
  d.test = widen(cache.test());
  d.train = widen(cache.train());
  d.val = widen(cache.val());
  for (int k = 0; k < cache.num_folds(); ++k) {
    d.fold_train.push_back(widen(cache.fold_train(k)));
    d.fold_val.push_back(widen(cache.fold_val(k)));
  }
  d.samples = std::make_unique<CacheSamples>(std::move(cache), options.augment.mode == "online");
  return d;
}

RunOutcome run_training(const RunConfig& config, const Dataset& dataset, int fold,
                        const std::string& out_dir, bool resume, const std::string& label) {
  const std::string metrics_path = out_dir + "/metrics.json";
  RunOutcome outcome;
  if (fs::exists(metrics_path)) {
    const nlohmann::json done = read_json(metrics_path);
    if (done.value("config", nlohmann::json()) == config.json) {
      std::cerr << label << ": already finished (" << metrics_path << "), skipped\n";
      outcome.test_scores = done.at("test");
      outcome.training.finished = true;
      outcome.training.best_val_maxf = done.value("best_val_maxf", -1.0);
      outcome.training.best_epoch = done.value("best_epoch", -1);
      return outcome;
    }
    if (!resume)
      throw std::runtime_error(out_dir + ": holds a finished run of a different config; choose another --out");
  }
  const bool has_last = fs::exists(out_dir + "/last.safetensors");
  if (has_last && !resume)
    throw std::runtime_error(out_dir + ": holds an unfinished run; continue it with --resume or choose another --out");

  const bool cv = fold >= 0;
  if (cv && fold >= static_cast<int>(dataset.fold_train.size()))
    throw std::runtime_error("--fold " + std::to_string(fold) + ": the config has " +
                             std::to_string(dataset.fold_train.size()) + " folds (data.folds)");
  const Subset train = dataset.subset(cv ? dataset.fold_train[static_cast<std::size_t>(fold)] : dataset.train);
  const Subset val = dataset.subset(cv ? dataset.fold_val[static_cast<std::size_t>(fold)] : dataset.val);

  TrainOptions options;
  options.config = config;
  options.out_dir = out_dir;
  options.resume = resume && has_last;
  options.label = label;
  options.fold = fold;
  outcome.training = train_model(options, train, val);
  if (!outcome.training.finished) return outcome;

  // Score the best checkpoint on the held-out test frames at full resolution.
  fusion::FusionModel model(config.model);
  load_run_checkpoint(outcome.training.best_checkpoint, model, nullptr, config.json);
  FrameScoring scoring;
  scoring.dataset_root = dataset.root;
  scoring.bev = config.eval.bev;
  scoring.pictures = config.eval.pictures;
  scoring.pictures_dir = out_dir + "/pictures";
  scoring.batch = config.train.batch;
  const FrameScores scores = score_frames(model, dataset.subset(dataset.test), scoring);
  outcome.test_scores = scores_to_json(scores);
  write_json(metrics_path, {{"config", config.json},
                            {"fold", fold},
                            {"best_epoch", outcome.training.best_epoch},
                            {"best_val_maxf", outcome.training.best_val_maxf},
                            {"epochs", outcome.training.epochs_done},
                            {"steps", outcome.training.steps},
                            {"test_frames", dataset.test.size()},
                            {"test", outcome.test_scores}});
  return outcome;
}

namespace {

eval::FoldResult fold_result(int fold, const nlohmann::json& test_scores, const std::string& what) {
  eval::FoldResult r;
  r.fold = fold;
  r.perspective = eval::category_metrics_from_json(test_scores.at("perspective"), what);
  if (test_scores.contains("bev"))
    r.bev = eval::category_metrics_from_json(test_scores.at("bev"), what);
  return r;
}

std::string inputs_label(const RunConfig& config) {
  std::string s;
  for (const auto& m : config.data.inputs) s += (s.empty() ? "" : "+") + m;
  return s;
}

// Cross-validates into out_dir; the folds done so far, in `model`. False when interrupted.
bool cross_validate(const RunConfig& config, const std::string& out_dir,
                    eval::ModelResult& model) {
  const int folds = config.data.split.folds;
  if (folds < 2)
    throw std::runtime_error("data.folds: cross-validation needs at least 2 folds, got " +
                             std::to_string(folds));
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec || !fs::is_directory(out_dir))
    throw std::runtime_error(out_dir + ": cannot create the output folder: " + ec.message());
  // The temp files of writes killed here before (each fold's folder cleans its own).
  nn::remove_stale_temp_files(out_dir, [](const std::string& name) {
    return name == "config.resolved.json" || name == "report.md" || name == "report.csv" ||
           name == "report.json";
  });
  write_resolved_config(out_dir + "/config.resolved.json", config.json);
  const Dataset dataset = open_dataset(config.data);
  for (int k = 0; k < folds; ++k) {
    const std::string label =
        model.name + " fold " + std::to_string(k + 1) + "/" + std::to_string(folds);
    const RunOutcome outcome = run_training(config, dataset, k, out_dir + "/fold_" + std::to_string(k),
                                            /*resume=*/true, label);
    if (outcome.training.interrupted) return false;
    model.folds.push_back(fold_result(k, outcome.test_scores, out_dir + "/fold_" + std::to_string(k)));
  }
  return true;
}

eval::ModelResult model_row(const RunConfig& config, const std::string& name) {
  eval::ModelResult m;
  m.name = name;
  m.topology = config.model.topology;
  m.inputs = inputs_label(config);
  return m;
}

}  // namespace

nlohmann::json run_cross_validation(const RunConfig& config, const std::string& out_dir,
                                    const std::string& model_name) {
  eval::ModelResult model = model_row(config, model_name);
  const bool complete = cross_validate(config, out_dir, model);
  eval::ReportOptions options;
  options.title = "Cross-validation: " + model_name + " (" + std::to_string(model.folds.size()) +
                  (complete ? "" : " finished") + " folds)";
  if (!model.folds.empty()) eval::write_report(out_dir, {model}, options);
  return eval::report_json({model}, options);
}

int run_ablation(const std::string& grid_path, const std::vector<std::string>& overrides,
                 const std::string& out_dir, bool strict) {
  // Loading the grid validates every run first: an impossible combination fails here, before
  // any training starts.
  std::vector<GridRun> runs = load_grid(grid_path, overrides);
  for (GridRun& run : runs) run.config.data.strict = strict;
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec || !fs::is_directory(out_dir))
    throw std::runtime_error(out_dir + ": cannot create the output folder: " + ec.message());
  nn::remove_stale_temp_files(out_dir, [](const std::string& name) {
    return name == "ablation.md" || name == "ablation.csv" || name == "ablation.json";
  });
  std::vector<eval::ModelResult> rows;
  int failed = 0;
  for (std::size_t i = 0; i < runs.size(); ++i) {
    const GridRun& run = runs[i];
    std::cerr << "ablate: run " << i + 1 << "/" << runs.size() << ": " << run.name << "\n";
    eval::ModelResult model = model_row(run.config, run.name);
    bool complete = true;
    try {
      complete = cross_validate(run.config, out_dir + "/" + run.name, model);
    } catch (const std::exception& e) {
      model.folds.clear();
      model.error = e.what();
      ++failed;
      std::cerr << "ablate: run " << run.name << " failed: " << e.what() << "\n";
    }
    rows.push_back(model);
    eval::write_ablation_report(out_dir, rows);  // after every run: the table so far
    if (!complete) break;  // interrupted: the next ablate call continues from here
  }
  return failed;
}

}  // namespace roadfuse::train
