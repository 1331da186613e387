#pragma once
// `roadfuse compare`: cv runs (or train runs of one fold) made separately, compared as an ablation compares its rows: the
// summary table (best mean in bold among models that are not degenerate) and, for every pair,
// which differences of test MaxF are larger than fold noise (eval/comparison.h,
// docs/STATISTICS.md). The runs must share their folds and test frames: the same split keys (data.seed,
// test_frames, folds, val_fraction, max_frames), the same fold numbers finished, and (where the folds kept per-frame counts) the same
// test frame ids per fold; otherwise the comparison is refused, naming the run and what differs.
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

#include "eval/report.h"

namespace roadfuse::train {

// Each run folder as a report row: its name (the folder's), topology and inputs (its
// config.resolved.json), and every fold's test scores (fold_<k>/metrics.json; a train run's
// metrics.json is its one fold). With one fold only the bootstrap over test frames can tell a
// difference from noise. Throws naming the folder when it is not a finished run.
eval::ModelResult cv_run_result(const std::string& run_dir);

// Compares the runs (two or more) and writes out_dir/compare.{md,csv,json,tex} (with the provenance
// of this comparison and the runs' folders, "runs") and report.html. Returns the json.
nlohmann::json compare_runs(const std::vector<std::string>& run_dirs, const std::string& out_dir);

}  // namespace roadfuse::train
