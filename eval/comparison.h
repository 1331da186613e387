#pragma once
// Pairwise comparisons of models evaluated on the same folds and test frames: which
// differences of a test metric are larger than fold noise (eval/statistics.h for the tests,
// docs/STATISTICS.md for the formulas and the caveats of five folds).
//
// For each pair of models with scores (failed models are left out), over the folds both have:
// the mean difference A - B with its 95 % Student-t interval, the paired t-test and the
// Wilcoxon signed-rank test, and, where every one of those folds of both models has its test
// frames' counts (FoldResult::frames), the paired bootstrap over test frames of the pooled MaxF
// (each frame's counts summed over those folds; the same resamples for every model).
// A is the model with the higher mean, so the difference is >= 0; "A better than B" holds only
// where the interval of the fold-wise difference lies above 0, or, where the pair has a single
// fold (no fold-wise interval: train runs, a demo's fold 0), where the bootstrap's does.
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "eval/report.h"
#include "eval/statistics.h"

namespace roadfuse::eval {

struct PairComparison {
  std::size_t a = 0, b = 0;  // indices into the models; a has the higher mean (ties: the earlier)
  std::vector<int> folds;    // the folds both have
  PairedDifference difference;
  TestResult t_test, wilcoxon;
  std::optional<BootstrapResult> bootstrap;  // pooled MaxF over frames, when both have frames
  bool a_better() const {
    if (difference.ci_low) return *difference.ci_low > 0;
    return bootstrap && bootstrap->ci_low > 0;
  }
  // What decided a_better: "folds" (the fold-wise interval), "bootstrap" (one fold: the interval
  // over test frames) or "none" (neither interval exists).
  const char* better_by() const { return difference.ci_low ? "folds" : bootstrap ? "bootstrap" : "none"; }
};

struct ComparisonOptions {
  std::string view = "perspective";
  std::string category = "all";
  Metric metric = Metric::maxf;  // the fold-wise metric; the bootstrap is always pooled MaxF
  bool bootstrap = true;
  BootstrapOptions bootstrap_options;
};

// Every pair i < j of the models that have folds, in row order. Throws std::invalid_argument
// when two models' frames of the same fold are not the same test frames (eval/statistics.h).
std::vector<PairComparison> compare_models(const std::vector<ModelResult>& models,
                                           const ComparisonOptions& options = {});

// The fold-wise values of the metric, by fold number.
std::map<int, double> fold_values(const ModelResult& model, const std::string& view,
                                  const std::string& category, Metric metric);

}  // namespace roadfuse::eval
