#include "train/runs/runs.h"

#include <algorithm>
#include <csignal>
#include <filesystem>
#include <iostream>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "data/cache.h"
#include "data/corruptions.h"
#include "data/fingerprint.h"
#include "data/hash.h"
#include "eval/per_frame.h"
#include "eval/provenance.h"
#include "eval/report.h"
#include "eval/report_html.h"
#include "fusion/summary.h"
#include "train/core/config.h"
#include "nn/atomic_file.h"
#include "train/runs/cells.h"
#include "train/core/checkpoint_io.h"
#include "train/apply/evaluate.h"
#include "train/core/interrupt.h"
#include "train/core/outputs.h"
#include "train/core/progress.h"
#include "train/runs/run_lock.h"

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

}  // namespace

// A run folder's models carry on only with the data and the training they were made with.
// - Another data config: its models would be resumed, or re-scored when finished, on inputs
//   their weights never saw.
// - Another train config: a finished fold would be "resumed" to more epochs on a schedule it
//   never had, or re-scored and filed under a config it was not trained with.
// Either is a wrong number with nothing to say so. `stored` is the folder's config (a
// checkpoint's or a finished run's metrics.json); both are resolved first, so a key that the
// stored one predates counts at its default. The eval section may differ: it only scores.
// Another model section is another architecture, which the checkpoint loader refuses.
void check_same_run(const nlohmann::json& stored_raw, const std::string& stored_name,
                    const nlohmann::json& config, const std::string& out_dir) {
  const nlohmann::json stored = validate_config(stored_raw, stored_name);
  // A dataset or cache may move; threads and log lines are how a run runs, not what it trains.
  std::string difference;
  first_difference(stored.at("data"), config.at("data"), "data", {"data.root", "data.cache_dir"}, difference);
  if (!difference.empty())
    throw std::runtime_error(out_dir + ": holds a run trained with another data config (" + difference +
                             "); continuing it would score its models on inputs they were not "
                             "trained on: choose another --out, or remove the folder to start again");
  first_difference(stored.at("train"), config.at("train"), "train",
                   {"train.threads", "train.log_every", "train.tensorboard"}, difference);
  if (!difference.empty())
    throw std::runtime_error(out_dir + ": holds a run trained with another train config (" + difference +
                             "); continuing it would not give the run this config asks for: choose "
                             "another --out, or remove the folder to start again");
}

namespace {

// The cache as the trainer's sample set. Training reads (epoch >= 0) get the online
// augmentation (mode "online") and then the robust-training step (data.augment.corruptions,
// modality_dropout; data/corruptions.h), both after the cache, so cached samples never change.
class CacheSamples : public SampleSet {
 public:
  CacheSamples(data::CacheView cache, const data::DataOptions& options)
      : cache_(std::move(cache)),
        online_(options.augment.mode == "online"),
        augment_(options.augment),
        seed_(options.split.seed) {}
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
    } else {
      std::copy_n(cache_.input(k), planes, input);
      const uint8_t* r = cache_.road(k);
      const uint8_t* v = cache_.valid(k);
      for (std::size_t p = 0; p < plane; ++p) {
        road[p] = r[p];
        valid[p] = v[p];
      }
    }
    const data::SampleInfo& info = cache_.info(k);
    if (epoch >= 0 && !info.test && (!augment_.corruptions.empty() || augment_.modality_dropout > 0))
      data::corrupt_planes_online(augment_,
                                  data::seed_from_key("robust/" + std::to_string(seed_) + "/" +
                                                      std::to_string(epoch) + "/" + info.id),
                                  input, cache_.inputs(), height(), width());
  }
  std::string source_id(int64_t i) const override { return cache_.info(static_cast<int>(i)).source; }
  std::string category(int64_t i) const override { return cache_.info(static_cast<int>(i)).category; }
  bool is_original(int64_t i) const override { return cache_.info(static_cast<int>(i)).copy == 0; }

 private:
  data::CacheView cache_;
  bool online_;
  data::AugmentOptions augment_;
  int64_t seed_;
};

std::vector<int64_t> widen(const std::vector<int>& v) { return {v.begin(), v.end()}; }

}  // namespace

Dataset open_dataset(const data::DataOptions& options) {
  check_outside_datasets(options.cache_dir, "data.cache_dir", {options.root});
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
  d.fingerprint = data::dataset_fingerprint(cache.dir());
  d.samples = std::make_unique<CacheSamples>(std::move(cache), options);
  return d;
}

namespace {

// A finished run's metrics.json against the checkpoints beside it: a hand-edited or copied file
// would put numbers into a report that no model of this folder made.
void check_finished_metrics(const nlohmann::json& done, int fold, const std::string& out_dir,
                            const std::string& metrics_path) {
  const auto refuse = [&](const std::string& what) {
    return std::runtime_error(metrics_path + ": " + what + "; the file does not describe this folder's model "
                              "(edited, or copied from another run): remove it to score the run again");
  };
  const auto number = [&](const char* key) {
    const auto it = done.find(key);
    if (it == done.end() || !it->is_number()) throw refuse(std::string("no number '") + key + "'");
    return it->get<double>();
  };
  if (number("fold") != fold)
    throw refuse("records fold " + done.at("fold").dump() + ", but this is the folder of " +
                 (fold < 0 ? std::string("the plain train/val split (fold -1)") : "fold " + std::to_string(fold)));
  const std::string best_path = out_dir + "/best.safetensors";
  if (!fs::exists(best_path)) throw refuse("there is no " + best_path + " beside it");
  const RunState best = checkpoint_state(best_path);
  std::string difference;
  first_difference(checkpoint_config(best_path), done.at("config"), "config", {"config.data.root", "config.data.cache_dir",
                   "config.train.threads", "config.train.log_every"}, difference);
  if (!difference.empty()) throw refuse("its config differs from " + best_path + "'s (" + difference + ")");
  if (best.fold != fold) throw refuse(best_path + " is of fold " + std::to_string(best.fold));
  if (number("best_epoch") != best.best_epoch)
    throw refuse("best_epoch is " + done.at("best_epoch").dump() + ", " + best_path + " says " +
                 std::to_string(best.best_epoch));
  if (number("best_val_maxf") != best.best_val_maxf)
    throw refuse("best_val_maxf is " + done.at("best_val_maxf").dump() + ", " + best_path + " says " +
                 nlohmann::json(best.best_val_maxf).dump());
  const std::string last_path = out_dir + "/last.safetensors";
  if (fs::exists(last_path)) {
    const RunState last = checkpoint_state(last_path);
    if (!last.finished) throw refuse(last_path + " is of an unfinished run");
    if (number("epochs") != last.epoch)
      throw refuse("epochs is " + done.at("epochs").dump() + ", " + last_path + " says " + std::to_string(last.epoch));
  }
  try {
    const nlohmann::json& all = done.at("test").at("perspective").at("all");
    const double maxf = all.at("maxf").get<double>();
    if (!(maxf >= 0 && maxf <= 1)) throw refuse("test.perspective.all.maxf " + all.at("maxf").dump() + " is not in [0, 1]");
    if (all.at("frames") != done.at("test_frames"))
      throw refuse("test.perspective.all.frames " + all.at("frames").dump() + " is not test_frames " +
                   done.at("test_frames").dump());
  } catch (const nlohmann::json::exception& e) {
    throw refuse(std::string("its test scores are incomplete (") + e.what() + ")");
  }
}

}  // namespace

RunFolderState check_run_folder(const RunConfig& config, int fold, const std::string& out_dir, bool resume) {
  const std::string metrics_path = out_dir + "/metrics.json";
  if (fs::exists(metrics_path)) {
    const nlohmann::json done = read_json(metrics_path);
    if (done.is_object() && done.value("config", nlohmann::json()) == config.json) {
      check_finished_metrics(done, fold, out_dir, metrics_path);
      return RunFolderState::finished;
    }
    if (!resume)
      throw std::runtime_error(out_dir + ": holds a finished run of a different config; choose another --out");
    check_same_run(done.is_object() ? done.value("config", nlohmann::json::object()) : nlohmann::json::object(),
                   metrics_path + " (stored config)", config.json, out_dir);
  }
  const std::string last_path = out_dir + "/last.safetensors";
  if (!fs::exists(last_path)) return RunFolderState::fresh;
  if (!resume)
    throw std::runtime_error(out_dir + ": holds an unfinished run; continue it with --resume or choose another --out");
  const nlohmann::json stored = checkpoint_config(last_path);
  check_same_run(stored, last_path + " (stored config)", config.json, out_dir);
  check_same_architecture(stored, config.json, last_path);
  return RunFolderState::unfinished;
}

RunOutcome run_training(const RunConfig& config, const Dataset& dataset, int fold,
                        const std::string& out_dir, bool resume, const std::string& label,
                        const Communicator& group, const std::string& continue_hint) {
  check_outside_datasets(out_dir, "--out", {dataset.root, config.data.root});
  // One run per folder: rank 0 of the group writes it (the lock is taken before the checks, so
  // that nothing changes between them and the writes).
  std::optional<RunFolderLock> lock;
  if (group.is_root()) lock.emplace(out_dir);
  const std::string metrics_path = out_dir + "/metrics.json";
  const eval::ProvenanceClock clock;
  RunOutcome outcome;
  const RunFolderState state = check_run_folder(config, fold, out_dir, resume);
  if (state == RunFolderState::finished) {
    const nlohmann::json done = read_json(metrics_path);
    if (done.at("test_frames") != dataset.test.size())
      throw std::runtime_error(metrics_path + ": test_frames is " + done.at("test_frames").dump() + ", but the config's "
                               "test split has " + std::to_string(dataset.test.size()) + " frames; the file does not "
                               "describe this folder's model: remove it to score the run again");
    if (group.is_root()) std::cerr << label << ": already finished (" << metrics_path << "), skipped\n";
    outcome.test_scores = done.at("test");
    outcome.training.finished = true;
    outcome.training.best_val_maxf = done.value("best_val_maxf", -1.0);
    outcome.training.best_epoch = done.value("best_epoch", -1);
    return outcome;
  }
  const bool has_last = state == RunFolderState::unfinished;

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
  options.group = &group;
  options.dataset_root = dataset.root;
  options.provenance = [&] { return clock.record(config.json, dataset.fingerprint, group.size()); };
  options.continue_hint = continue_hint;
  outcome.training = train_model(options, train, val);
  if (!outcome.training.finished || !group.is_root()) return outcome;

  // Score the best checkpoint on the held-out test frames at full resolution.
  fusion::FusionModel model(config.model);
  load_run_checkpoint(outcome.training.best_checkpoint, model, nullptr, config.json);
  FrameScoring scoring;
  scoring.dataset_root = dataset.root;
  scoring.bev = config.eval.bev;
  scoring.view = config.data.view;
  scoring.pictures = config.eval.pictures;
  scoring.pictures_dir = out_dir + "/pictures";
  scoring.title = label;
  scoring.batch = config.train.batch;
  std::vector<eval::FrameCounts> frames;
  scoring.frames = &frames;
  const FrameScores scores = score_frames(model, dataset.subset(dataset.test), scoring);
  outcome.test_scores = scores_to_json(scores);
  // Per frame: the scores at this fold's MaxF thresholds, and the counts the bootstrap needs.
  if (!scores.perspective.empty()) {
    std::optional<int> bev_threshold;
    if (!scores.bev.empty()) bev_threshold = scores.bev.metrics(eval::RoadEvaluator::kAll).threshold_byte;
    eval::write_per_frame_csv(out_dir + "/" + eval::kPerFrameCsv, frames,
                              scores.perspective.metrics(eval::RoadEvaluator::kAll).threshold_byte, bev_threshold);
    eval::write_frame_counts(out_dir + "/" + eval::kPerFrameCounts, frames);
  }
  write_json(metrics_path, {{"config", config.json},
                            {"fold", fold},
                            {"best_epoch", outcome.training.best_epoch},
                            {"best_val_maxf", outcome.training.best_val_maxf},
                            {"epochs", outcome.training.epochs_done},
                            {"steps", outcome.training.steps},
                            {"test_frames", dataset.test.size()},
                            {"test", outcome.test_scores},
                            {"provenance", clock.record(config.json, dataset.fingerprint, group.size())}});
  return outcome;
}

eval::FoldResult fold_result(int fold, const nlohmann::json& test_scores, const std::string& what) {
  eval::FoldResult r;
  r.fold = fold;
  r.perspective = eval::category_metrics_from_json(test_scores.at("perspective"), what);
  if (test_scores.contains("bev"))
    r.bev = eval::category_metrics_from_json(test_scores.at("bev"), what);
  // The per-frame counts of the paired bootstrap, where this fold kept them (`what` is its folder).
  const std::string counts = what + "/" + eval::kPerFrameCounts;
  if (fs::exists(counts)) r.frames = eval::view_frames(eval::read_frame_counts(counts), "perspective");
  return r;
}

namespace {


std::string inputs_label(const RunConfig& config) {
  std::string s;
  for (const auto& m : config.data.inputs) s += (s.empty() ? "" : "+") + m;
  return s;
}

// The cross-validation folder before its folds: created, tidied, its resolved config written.
void prepare_cv_folder(const RunConfig& config, const std::string& out_dir) {
  const int folds = config.data.split.folds;
  if (folds < 2)
    throw std::runtime_error("data.folds: cross-validation needs at least 2 folds, got " +
                             std::to_string(folds));
  check_outside_datasets(out_dir, "--out", {config.data.root});
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec || !fs::is_directory(out_dir))
    throw std::runtime_error(out_dir + ": cannot create the output folder: " + ec.message());
  // The temp files of writes killed here before (each fold's folder cleans its own).
  nn::remove_stale_temp_files(out_dir, [](const std::string& name) {
    return name == "config.resolved.json" || name == "report.md" || name == "report.csv" ||
           name == "report.json" || name == "report.tex" || name == "report.html";
  });
  write_resolved_config(out_dir + "/config.resolved.json", config.json);
}

// Every fold folder of a cross-validation, checked before anything is written
// (check_run_folder): a run that would be refused leaves the folder as it was.
void check_cv_folder(const RunConfig& config, const std::string& out_dir) {
  check_outside_datasets(out_dir, "--out", {config.data.root});
  for (int k = 0; k < config.data.split.folds; ++k)
    check_run_folder(config, k, out_dir + "/fold_" + std::to_string(k), /*resume=*/true);
}

// cv and ablate continue an interrupted fold by themselves: the same command again.
const char kContinueCells[] = "run the same command again to continue";

std::string fold_label(const std::string& name, int fold, int folds) {
  return name + " fold " + std::to_string(fold + 1) + "/" + std::to_string(folds);
}

// Cross-validates into out_dir; the folds done so far, in `model`. False when interrupted.
// Fold k is cell first_cell + k of `overall`.
bool cross_validate(const RunConfig& config, const std::string& out_dir,
                    eval::ModelResult& model, OverallProgress& overall, std::size_t first_cell) {
  const int folds = config.data.split.folds;
  check_cv_folder(config, out_dir);
  prepare_cv_folder(config, out_dir);
  const Dataset dataset = open_dataset(config.data);
  for (int k = 0; k < folds; ++k) {
    const std::string label = fold_label(model.name, k, folds);
    const std::string fold_dir = out_dir + "/fold_" + std::to_string(k);
    const std::size_t cell = first_cell + static_cast<std::size_t>(k);
    const bool finished_before = fs::exists(fold_dir + "/metrics.json");
    overall.start(cell);
    const RunOutcome outcome = run_training(config, dataset, k, fold_dir, /*resume=*/true, label, self(),
                                            kContinueCells);
    if (outcome.training.interrupted) return false;
    overall.finish(cell, !finished_before);
    model.folds.push_back(fold_result(k, outcome.test_scores, out_dir + "/fold_" + std::to_string(k)));
  }
  return true;
}

// The provenance record of a report over `configs` (a cv's one, an ablation's runs in order):
// the dataset fingerprint of their caches, or, when the runs read several, the FNV-1a 64 of
// that list ("" for a cache that is missing, as a run that failed before building it).
nlohmann::json report_provenance(const eval::ProvenanceClock& clock,
                                 const std::vector<const RunConfig*>& configs, int ranks) {
  nlohmann::json jsons = nlohmann::json::array();
  std::vector<std::string> fingerprints;
  for (const RunConfig* c : configs) {
    jsons.push_back(c->json);
    std::string fingerprint;
    try {
      fingerprint = data::dataset_fingerprint(c->data);
    } catch (const std::exception&) {
    }
    fingerprints.push_back(fingerprint);
  }
  const std::string dataset = eval::combined_fingerprint(fingerprints);
  return clock.record(configs.size() == 1 ? jsons.front() : jsons, dataset, ranks);
}

eval::ModelResult model_row(const RunConfig& config, const std::string& name) {
  eval::ModelResult m;
  m.name = name;
  // Siamese streams are their own ablation row beside the unshared topology.
  m.topology = config.model.topology + (config.model.share_weights ? " (shared weights)" : "");
  // A model trained in bird's-eye view says so; its perspective scores are its output warped back.
  if (config.data.view == "bev") m.topology += " (trained in BEV)";
  m.inputs = inputs_label(config);
  return m;
}

// --- over the ranks of an MPI job (train/runs/cells.h) ---

// A rank's datasets, each opened (its cache built or waited for, data/cache.h) when the rank
// gets its first cell of that data config.
class DatasetShelf {
 public:
  const Dataset& get(const RunConfig& config) {
    const std::string key = config.json.at("data").dump();
    auto it = open_.find(key);
    if (it == open_.end()) it = open_.emplace(key, open_dataset(config.data)).first;
    return it->second;
  }

 private:
  std::map<std::string, Dataset> open_;
};

// A cell's relative cost: multiply-accumulates of one training image x epochs. The MACs of a
// conv are proportional to its output area, so a 2^depth square image gives the per-pixel
// count cheaply and exactly; scaled to the padded training size.
double cell_cost(const RunConfig& config) {
  fusion::FusionModel model(config.model);
  const int64_t tile = int64_t{1} << config.model.depth;
  const fusion::Summary summary = fusion::summarize(model, tile, tile);
  const auto [height, width] = model.padded_size(config.data.height, config.data.width);
  return static_cast<double>(summary.total_macs) * static_cast<double>(height * width) /
         static_cast<double>(tile * tile) * config.train.epochs;
}

CellOutcome train_cell(const RunConfig& config, const Dataset& dataset, int fold,
                       const std::string& run_dir, const std::string& label) {
  const std::string fold_dir = run_dir + "/fold_" + std::to_string(fold);
  const RunOutcome r = run_training(config, dataset, fold, fold_dir, /*resume=*/true, label, self(), kContinueCells);
  CellOutcome outcome;
  outcome.status = r.training.interrupted ? CellOutcome::Status::Interrupted : CellOutcome::Status::Done;
  outcome.test = r.test_scores;
  return outcome;
}

std::size_t count_done(const std::vector<CellOutcome>& outcomes) {
  return static_cast<std::size_t>(std::count_if(outcomes.begin(), outcomes.end(), [](const CellOutcome& o) {
    return o.status == CellOutcome::Status::Done;
  }));
}

bool any_interrupted(const std::vector<CellOutcome>& outcomes, const std::string& what) {
  const bool interrupted = std::any_of(outcomes.begin(), outcomes.end(), [](const CellOutcome& o) {
    return o.status == CellOutcome::Status::Interrupted;
  });
  if (!interrupted) return false;
  std::cerr << what << ": interrupted with " << count_done(outcomes) << " of " << outcomes.size()
            << " cells finished (the others saved their checkpoints); run the same command again "
               "to continue, no report written yet\n";
  if (!interrupt_requested()) note_interrupt(SIGINT);  // another rank saw the signal
  return true;
}

nlohmann::json distributed_cross_validation(const RunConfig& config, const std::string& out_dir,
                                            const std::string& model_name) {
  const eval::ProvenanceClock clock;
  const Communicator& group = world();
  const int folds = config.data.split.folds;
  // Rank 0 locks the folder, checks every fold and writes the folder's config; each cell's rank
  // locks its fold's folder while it trains it.
  std::optional<RunFolderLock> lock;
  if (group.is_root()) {
    check_outside_datasets(out_dir, "--out", {config.data.root});
    lock.emplace(out_dir);
    check_cv_folder(config, out_dir);
    prepare_cv_folder(config, out_dir);
  }
  group.barrier();
  std::vector<Cell> cells;
  const double cost = group.is_root() ? cell_cost(config) : 0.0;
  for (int k = 0; k < folds; ++k)
    cells.push_back({0, k, cost, fs::exists(out_dir + "/fold_" + std::to_string(k) + "/metrics.json")});
  DatasetShelf shelf;
  const std::vector<CellOutcome> outcomes = run_cells(group, cells, [&](const Cell& cell) {
    return train_cell(config, shelf.get(config), cell.fold, out_dir,
                      rank_prefix() + fold_label(model_name, cell.fold, folds));
  }, {}, "cv");
  if (!group.is_root()) return {};
  if (any_interrupted(outcomes, "cv")) return {};
  eval::ModelResult model = model_row(config, model_name);
  for (int k = 0; k < folds; ++k) {
    const CellOutcome& o = outcomes[static_cast<std::size_t>(k)];
    // As one process: the first failed fold is the error (later folds were not handed out).
    if (o.status == CellOutcome::Status::Failed) throw std::runtime_error(o.error);
    model.folds.push_back(fold_result(k, o.test, out_dir + "/fold_" + std::to_string(k)));
  }
  eval::ReportOptions options;
  options.title = "Cross-validation: " + model_name + " (" + std::to_string(model.folds.size()) + " folds" +
                  (config.data.view == "bev" ? ", trained in bird's-eye view: perspective scores are its BEV output warped back" : "") + ")";
  options.provenance = report_provenance(clock, {&config}, group.size());
  eval::write_report(out_dir, {model}, options);
  eval::write_report_html(out_dir, eval::ReportKind::cv);
  return eval::report_json({model}, options);
}

// Creates an ablation's output folder and removes the temp files its killed table writes left.
void make_ablation_folder(const std::string& out_dir) {
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec || !fs::is_directory(out_dir))
    throw std::runtime_error(out_dir + ": cannot create the output folder: " + ec.message());
  nn::remove_stale_temp_files(out_dir, [](const std::string& name) {
    return name == "ablation.md" || name == "ablation.csv" || name == "ablation.json" ||
           name == "ablation.tex" || name == "report.html";
  });
}

void check_ablation_folder(const std::string& out_dir, const std::vector<GridRun>& runs) {
  std::vector<std::string> roots;
  for (const GridRun& run : runs) roots.push_back(run.config.data.root);
  check_outside_datasets(out_dir, "--out", roots);
}

int distributed_ablation(const std::vector<GridRun>& runs, const std::string& out_dir) {
  const eval::ProvenanceClock clock;
  const Communicator& group = world();
  std::vector<bool> failed_before(runs.size(), false);
  std::vector<std::string> errors(runs.size());
  std::optional<RunFolderLock> lock;
  if (group.is_root()) {
    check_ablation_folder(out_dir, runs);
    lock.emplace(out_dir);
    for (const GridRun& run : runs) check_cv_folder(run.config, out_dir + "/" + run.name);
    make_ablation_folder(out_dir);
    for (std::size_t i = 0; i < runs.size(); ++i) {
      try {
        prepare_cv_folder(runs[i].config, out_dir + "/" + runs[i].name);
      } catch (const std::exception& e) {
        failed_before[i] = true;
        errors[i] = e.what();
      }
    }
  }
  group.barrier();
  std::vector<Cell> cells;
  for (std::size_t i = 0; i < runs.size(); ++i) {
    const double cost = group.is_root() && !failed_before[i] ? cell_cost(runs[i].config) : 0.0;
    for (int k = 0; k < runs[i].config.data.split.folds; ++k)
      cells.push_back({static_cast<int>(i), k, cost,
                       fs::exists(out_dir + "/" + runs[i].name + "/fold_" + std::to_string(k) + "/metrics.json")});
  }
  DatasetShelf shelf;
  const std::vector<CellOutcome> outcomes = run_cells(group, cells, [&](const Cell& cell) {
    const GridRun& run = runs[static_cast<std::size_t>(cell.run)];
    return train_cell(run.config, shelf.get(run.config), cell.fold, out_dir + "/" + run.name,
                      rank_prefix() + fold_label(run.name, cell.fold, run.config.data.split.folds));
  }, failed_before, "ablate");
  if (!group.is_root()) return 0;
  if (any_interrupted(outcomes, "ablate")) return 0;
  std::vector<eval::ModelResult> rows;
  int failed = 0;
  for (std::size_t i = 0; i < runs.size(); ++i) {
    eval::ModelResult model = model_row(runs[i].config, runs[i].name);
    std::string error = errors[i];
    for (std::size_t c = 0; c < cells.size() && error.empty(); ++c) {
      if (cells[c].run != static_cast<int>(i)) continue;
      const CellOutcome& o = outcomes[c];
      if (o.status == CellOutcome::Status::Failed) error = o.error;
      else model.folds.push_back(fold_result(cells[c].fold, o.test,
                                             out_dir + "/" + runs[i].name + "/fold_" + std::to_string(cells[c].fold)));
    }
    if (!error.empty()) {
      model.folds.clear();
      model.error = error;
      ++failed;
      std::cerr << "ablate: run " << runs[i].name << " failed: " << error << "\n";
    }
    rows.push_back(model);
  }
  std::vector<const RunConfig*> configs;
  for (const GridRun& run : runs) configs.push_back(&run.config);
  eval::write_ablation_report(out_dir, rows, "Ablation: topology x inputs",
                              report_provenance(clock, configs, group.size()));
  eval::write_report_html(out_dir, eval::ReportKind::ablation);
  return failed;
}

}  // namespace

nlohmann::json run_cross_validation(const RunConfig& config, const std::string& out_dir,
                                    const std::string& model_name) {
  if (world().size() > 1) return distributed_cross_validation(config, out_dir, model_name);
  const eval::ProvenanceClock clock;
  check_outside_datasets(out_dir, "--out", {config.data.root});
  const RunFolderLock lock(out_dir);
  eval::ModelResult model = model_row(config, model_name);
  const std::size_t folds = static_cast<std::size_t>(std::max(0, config.data.split.folds));
  OverallProgress overall("cv", std::vector<double>(folds, 1.0));  // the folds cost the same
  const bool complete = cross_validate(config, out_dir, model, overall, 0);
  eval::ReportOptions options;
  options.title = "Cross-validation: " + model_name + " (" + std::to_string(model.folds.size()) +
                  (complete ? "" : " finished") + " folds)";
  options.provenance = report_provenance(clock, {&config}, 1);
  if (!model.folds.empty()) {
    eval::write_report(out_dir, {model}, options);
    eval::write_report_html(out_dir, eval::ReportKind::cv);
  }
  return eval::report_json({model}, options);
}

int run_ablation(const std::string& grid_path, const std::vector<std::string>& overrides,
                 const std::string& out_dir, bool strict) {
  // Loading the grid validates every run first: an impossible combination fails here, before
  // any training starts.
  std::vector<GridRun> runs = load_grid(grid_path, overrides);
  for (GridRun& run : runs) run.config.data.strict = strict;
  if (world().size() > 1) return distributed_ablation(runs, out_dir);
  const eval::ProvenanceClock clock;
  check_ablation_folder(out_dir, runs);
  const RunFolderLock lock(out_dir);
  // Every run's folds before anything is written: a refused run would otherwise replace the
  // finished table with "failed" rows.
  for (const GridRun& run : runs) check_cv_folder(run.config, out_dir + "/" + run.name);
  make_ablation_folder(out_dir);
  std::vector<eval::ModelResult> rows;
  std::vector<const RunConfig*> configs;  // of the runs so far
  // Every (run, fold) a cell of the overall ETA, weighted by its cost.
  std::vector<double> costs;
  std::vector<std::size_t> first_cell;
  for (const GridRun& run : runs) {
    first_cell.push_back(costs.size());
    costs.insert(costs.end(), static_cast<std::size_t>(std::max(0, run.config.data.split.folds)),
                 cell_cost(run.config));
  }
  OverallProgress overall("ablate", costs);
  int failed = 0;
  for (std::size_t i = 0; i < runs.size(); ++i) {
    const GridRun& run = runs[i];
    std::cerr << "ablate: run " << i + 1 << "/" << runs.size() << ": " << run.name << "\n";
    eval::ModelResult model = model_row(run.config, run.name);
    bool complete = true;
    try {
      complete = cross_validate(run.config, out_dir + "/" + run.name, model, overall, first_cell[i]);
    } catch (const std::exception& e) {
      for (int k = 0; k < run.config.data.split.folds; ++k)
        overall.drop(first_cell[i] + static_cast<std::size_t>(k));
      model.folds.clear();
      model.error = e.what();
      ++failed;
      std::cerr << "ablate: run " << run.name << " failed: " << e.what() << "\n";
    }
    rows.push_back(model);
    configs.push_back(&run.config);
    eval::write_ablation_report(out_dir, rows, "Ablation: topology x inputs",
                                report_provenance(clock, configs, 1));  // after every run: the table so far
    eval::write_report_html(out_dir, eval::ReportKind::ablation);
    if (!complete) break;  // interrupted: the next ablate call continues from here
  }
  return failed;
}

}  // namespace roadfuse::train
