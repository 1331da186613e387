#pragma once
// The runs behind the CLI: one training run, a cross-validation, an ablation grid, and
// evaluating or applying a checkpoint. Each writes into a run folder and can be resumed.
#include <nlohmann/json.hpp>

#include <memory>
#include <string>
#include <vector>

#include "eval/report.h"
#include "train/core/config_difference.h"
#include "train/core/samples.h"
#include "train/core/trainer.h"

namespace roadfuse::train {

// The "same run?" checks of a run folder, which run_training makes before it continues a run
// (its last.safetensors) or re-scores a finished one (its metrics.json).
//
// first_difference (train/core/config_difference.h) names the first key that differs.
//
// Throws, naming out_dir and the first key that differs, when `stored` (the folder's config, read
// from `stored_name`, which a bad stored config's error names) has another data section than
// `config` (data.root and data.cache_dir may differ) or another train section (train.threads and
// train.log_every may differ). Both are resolved first, so a key the stored config lacks counts at
// its default. The eval and model sections are not compared.
void check_same_run(const nlohmann::json& stored, const std::string& stored_name,
                    const nlohmann::json& config, const std::string& out_dir);

// The samples of a config's data section (from the cache, built if needed) and its splits as
// sample indices. Training subsets hold every augmented copy; test holds originals only.
struct Dataset {
  std::string root;  // the KITTI layout root
  std::string target = "road";  // data.target: what the ground truth of its samples is
  std::unique_ptr<SampleSet> samples;
  std::vector<int64_t> test, train, val;
  std::vector<std::vector<int64_t>> fold_train, fold_val;
  std::string fingerprint;  // data::dataset_fingerprint of its cache (data/fingerprint.h)
  Subset subset(const std::vector<int64_t>& indices) const { return {samples.get(), indices}; }
};
Dataset open_dataset(const data::DataOptions& options);

// What a run folder holds for fold `fold` (-1: the plain split) of `config`, checked without
// writing anything: the refusals run_training would make (a finished run of another config, an
// unfinished run without `resume`, another data or train config, another architecture), and a
// finished run's metrics.json checked against the folder's checkpoints (its fold, best epoch,
// best validation MaxF and epochs must be theirs, its config that of best.safetensors): a
// metrics.json that does not describe the folder's model is refused, naming the file.
enum class RunFolderState { fresh, unfinished, finished };
RunFolderState check_run_folder(const RunConfig& config, int fold, const std::string& out_dir, bool resume);

struct RunOutcome {
  TrainResult training;
  nlohmann::json test_scores;  // scores_to_json of the best checkpoint on the test frames
};

// Trains fold `fold` (or the plain train/val split when fold < 0) into out_dir, then scores the
// best checkpoint on the test frames into out_dir/metrics.json. A finished run folder is not
// trained again; an interrupted one continues when `resume` is set.
// Data parallel over `group` (train/core/trainer.h): every rank trains, rank 0 alone scores and
// writes; test_scores is empty on the other ranks. Rank 0 of `group` holds the folder's lock
// (train/runs/run_lock.h) while it runs. `continue_hint` is what an interrupt tells the user.
RunOutcome run_training(const RunConfig& config, const Dataset& dataset, int fold,
                        const std::string& out_dir, bool resume, const std::string& label,
                        const Communicator& group = self(),
                        const std::string& continue_hint = "continue with --resume");

// Every fold into out_dir/fold_<k>, then out_dir/report.{md,csv,json}. Finished folds are skipped.
// Every fold folder is checked (check_run_folder) before anything is written, so a refused run
// leaves the folder as it was; the folder is locked while the run lasts.
// Under MPI with more than one rank (world()), the folds are cells spread over the ranks
// (train/runs/cells.h) and rank 0 writes the same report once all are done; the others return {}.
nlohmann::json run_cross_validation(const RunConfig& config, const std::string& out_dir,
                                    const std::string& model_name);

// Every run of a grid file as a cross-validation into out_dir/<run name>/, then the ablation
// table out_dir/ablation.{md,csv,json}. Finished runs are skipped; a failed run is reported
// and the others go on. Returns the number of failed runs. Under MPI: every (run, fold) is a
// cell (train/runs/cells.h); rank 0 writes the table once all are done (the others return 0).
// Every run's folds are checked first (check_run_folder): one that would be refused ends the
// command before anything is written, and the finished table stays as it was.
// `strict` sets data.strict of every run (--strict).
int run_ablation(const std::string& grid_path, const std::vector<std::string>& overrides,
                 const std::string& out_dir, bool strict = false);

// One fold's row of a report from its test scores (metrics.json's "test"), with the per-frame
// counts of the paired bootstrap where the fold folder `what` kept them.
eval::FoldResult fold_result(int fold, const nlohmann::json& test_scores, const std::string& what);

}  // namespace roadfuse::train
