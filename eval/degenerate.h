#pragma once
// Degenerate models: a model that collapsed to a constant answer ("all road" or "no road") is
// flagged in the reports and never bolded, however its numbers compare.
//
// The rule, on a fold's test scores of the report's main category (perspective view; "all" by
// default), with share = positives / (positives + negatives), the share of road among the
// scored pixels:
// - constant at the operating point: at the MaxF threshold no pixel is predicted road
//   (TP + FP = 0) or every pixel is (FN + TN = 0);
// - all road in effect: recall >= 99.9 % and |precision - share| <= 0.5 points (0.005);
// - where the counts per byte are known (the fold's per-frame counts, summed): every scored
//   pixel has the same probability byte, i.e. the prediction is constant over the test set.
// A fold without road or without non-road pixels cannot be judged and is not flagged.
// A model is degenerate when any of its folds is: a collapsed fold makes its mean a mix of a
// model and a constant, which should not win a column.
#include <string>
#include <vector>

#include "eval/metrics.h"
#include "eval/report.h"

namespace roadfuse::eval {

inline constexpr double kDegenerateRecall = 0.999;
inline constexpr double kDegeneratePrecisionMargin = 0.005;

struct DegenerateCheck {
  bool degenerate = false;
  std::string reason;  // why, in words with the numbers (percent), "" when not degenerate
};

// One fold's scores at its MaxF threshold.
DegenerateCheck check_degenerate(const RoadMetrics& metrics);
// The counts of a whole test set: one occupied byte means a constant prediction.
DegenerateCheck check_degenerate(const RoadHistogram& histogram);

struct ModelDegeneracy {
  bool degenerate = false;
  std::vector<int> folds;  // the degenerate folds' numbers
  std::string reason;      // e.g. "folds 0, 2 of 5: recall 100.00 % with precision 31.20 % ..."
};
// Every fold of `model` with the category in perspective view (and its frames' counts, when
// present). A failed model (no folds) is not degenerate.
ModelDegeneracy check_degenerate(const ModelResult& model, const std::string& category = "all");

}  // namespace roadfuse::eval
