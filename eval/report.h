#pragma once
// Cross-validation and ablation reports: report.md (tables shaped like the thesis' Table 4.1),
// report.csv and report.json, all written atomically.
//
// Numbers in the Markdown and CSV are percent like the thesis (MaxF 97.02); the JSON keeps the
// raw fractions. Across folds: mean, sample standard deviation (n - 1) and
// CV = s / mean x 100. With fewer than two folds std and CV are undefined: "–" in Markdown,
// empty in CSV, null in JSON; likewise CV when the mean is 0.
// Bold marks the best row of each column group of a summary table: the highest mean and the
// lowest CV, compared as shown (2 decimals; ties all bold).
#include <nlohmann/json.hpp>

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "eval/metrics.h"

namespace roadfuse::eval {

// One fold's test-set scores, per category and "all".
struct FoldResult {
  int fold = 0;
  std::map<std::string, RoadMetrics> perspective;
  std::map<std::string, RoadMetrics> bev;  // empty when BEV was not scored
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
  // eval/provenance.h's record: write_report puts it into the JSON ("provenance") and ends the
  // Markdown with its block. Null: neither.
  nlohmann::json provenance;
};

std::string report_markdown(const std::vector<ModelResult>& models, const ReportOptions& options);
std::string report_csv(const std::vector<ModelResult>& models);
nlohmann::json report_json(const std::vector<ModelResult>& models, const ReportOptions& options);

// Writes <dir>/<stem>.md, .csv and .json (the folder must exist). Cross-validation of one or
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
