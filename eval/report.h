#pragma once
// Cross-validation and ablation reports: report.md (tables shaped like the thesis' Table 4.1),
// report.csv, report.json and report.tex (the headline table for a paper), all written
// atomically.
//
// Numbers in the Markdown and CSV are percent like the thesis (MaxF 97.02); the JSON keeps the
// raw fractions. Across folds: mean, sample standard deviation (n - 1) and
// CV = s / mean x 100. With fewer than two folds std and CV are undefined: "–" in Markdown,
// empty in CSV, null in JSON; likewise CV when the mean is 0.
// Bold marks, per metric column of a summary table, the highest mean among the models that are
// not degenerate (eval/degenerate.h), compared as shown (2 decimals; ties all bold); nothing is
// bold when fewer than two models have scores (the text says so). CV is never bold: a model
// that collapsed to a constant has CV 0.
// Degenerate models are marked "(degenerate)" in every table, listed with the reason, and
// flagged in the JSON ("degenerate": {"flag", "folds", "reason"}); the CSV is unchanged.
// With two or more models, the Markdown has a section "Which differences are real" and the JSON
// a "comparisons" array: every pair's test MaxF difference over the folds (eval/comparison.h),
// "better than" only where the 95 % interval lies above 0.
// report.tex: per view, the main category's table with booktabs rules, mean $\pm$ std per
// metric, the best mean in bold by the same rule, degenerate rows marked \dag.
#include <nlohmann/json.hpp>

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "eval/metrics.h"
#include "eval/statistics.h"

namespace roadfuse::eval {

// One fold's test-set scores, per category and "all".
struct FoldResult {
  int fold = 0;
  std::map<std::string, RoadMetrics> perspective;
  std::map<std::string, RoadMetrics> bev;  // empty when BEV was not scored
  // The test frames' counts in perspective view (eval/per_frame.h), for the paired bootstrap;
  // empty when the fold folder has none (runs scored before they were written).
  std::vector<FrameHistogram> frames;
};

// One row of a table: a model (one config) over its folds. A failed run has no folds and an
// error message, and is shown as failed.
struct ModelResult {
  std::string name;
  std::string topology;  // for ablation tables ("early", "cross", ...)
  std::string inputs;    // for ablation tables ("rgb+adi")
  std::vector<FoldResult> folds;
  std::string error;
};

struct Statistic {
  double mean = 0;
  std::optional<double> std;  // sample standard deviation
  std::optional<double> cv;   // std / mean x 100
  int count = 0;
};
Statistic summarize(const std::vector<double>& values);

// The thesis' columns, in its order.
enum class Metric { precision, recall, maxf, ap, iou };
const std::vector<Metric>& report_metrics();
const char* metric_label(Metric metric);  // "PRE", "REC", "MaxF", "AP", "IoU"
const char* metric_key(Metric metric);    // "precision", "recall", "maxf", "ap", "iou"
double metric_value(const RoadMetrics& m, Metric metric);

// Statistic of one metric over the folds of a model that have that view and category.
Statistic fold_statistic(const ModelResult& model, const std::string& view,
                         const std::string& category, Metric metric);

struct ReportOptions {
  std::string title = "Cross-validation report";
  std::string main_category = "all";  // the category of the headline table
  bool ablation = false;              // rows labelled Topology | Inputs instead of Model
  bool compare = true;                // the pairwise comparisons (two or more models)
  int bootstrap_resamples = 10000;    // 0: no bootstrap over test frames
  BootstrapOptions bootstrap;         // its seed and confidence (resamples from the line above)
  // eval/provenance.h's record: write_report puts it into the JSON ("provenance") and ends the
  // Markdown with its block. Null: neither.
  nlohmann::json provenance;
  // Written into the JSON as "runs" where not null: `roadfuse compare`'s run folders
  // ([{name, folder}]), where report.html finds each model's folds.
  nlohmann::json runs;
};

std::string report_markdown(const std::vector<ModelResult>& models, const ReportOptions& options);
std::string report_csv(const std::vector<ModelResult>& models);
nlohmann::json report_json(const std::vector<ModelResult>& models, const ReportOptions& options);
std::string report_tex(const std::vector<ModelResult>& models, const ReportOptions& options);

// Writes <dir>/<stem>.md, .csv, .json and .tex (the folder must exist). Cross-validation of one or
// more models: stem "report". Ablation: stem "ablation", rows topology x inputs.
void write_report(const std::string& dir, const std::vector<ModelResult>& models,
                  const ReportOptions& options = {}, const std::string& stem = "report");
void write_ablation_report(const std::string& dir, const std::vector<ModelResult>& models,
                           std::string title = "Ablation: topology x inputs",
                           const nlohmann::json& provenance = nullptr);

// RoadMetrics <-> JSON (fractions, counts), e.g. for a run's metrics.json. from_json throws
// naming `what` and the missing or mistyped field.
nlohmann::json metrics_to_json(const RoadMetrics& m);
RoadMetrics metrics_from_json(const nlohmann::json& j, const std::string& what);
nlohmann::json category_metrics_to_json(const std::map<std::string, RoadMetrics>& by_category);
std::map<std::string, RoadMetrics> category_metrics_from_json(const nlohmann::json& j,
                                                              const std::string& what);

}  // namespace roadfuse::eval
