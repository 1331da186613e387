#pragma once
// report.html: one self-contained page per run (cv, ablate, robustness, ensemble, compare), readable
// offline and attachable to an e-mail. CSS and JS (table sorting) inline, charts as inline SVG
// (eval/svg.h), pictures as data: URIs; the page requests no other file and no host.
//
// It is built from what the run folder holds, all optional except the run's JSON:
// - the run's JSON: report.json (cv), ablation.json (ablate), robustness.json, ensemble.json;
//   its "provenance" object (key/values) and, per model, "degenerate": {"flag", "reason"}
//   (eval/degenerate.h); an ablation's "comparisons" (eval/comparison.h: a, b,
//   mean_difference, ci95, t_test.p, wilcoxon.p, bootstrap, a_better; differences of test MaxF
//   as fractions; a flat mean_diff, ci_low, ci_high, p_t, p_wilcoxon, significant is read too);
// - per fold (cv: fold_K/, ablate: <model>/fold_K/): metrics.json (chosen epoch, loss),
//   metrics.jsonl (training loss per logged step, validation MaxF per epoch),
//   pictures/pr_curves.json (train/apply/evaluate.h), pictures/<frame>_overlay.png and
//   _gates.png, per_frame.csv (eval/per_frame.h: the worst frames by F1);
// - robustness: contact_sheet.png;
// - compare (`roadfuse compare`): compare.json's "runs" ([{name, folder}]) says where each
//   model's folds are: <folder>/fold_K/, or <folder> itself for a train run.
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace roadfuse::eval {

enum class ReportKind { cv, ablation, robustness, ensemble, compare };

// "report.json", "ablation.json", "robustness.json", "ensemble.json", "compare.json".
const char* report_json_name(ReportKind kind);

struct HtmlPicture {
  std::string frame;     // "um_000003"
  std::string category;  // "um" (the frame id's prefix)
  std::string kind;      // "overlay" or "gates"
  std::string data_uri;  // "data:image/jpeg;base64,..."
};

// A row of per_frame.csv (eval/per_frame.h), as fractions.
struct PerFrameRow {
  std::string frame, category, view;
  double f1 = 0, precision = 0, recall = 0;
};

struct FoldRecord {
  int fold = 0;
  nlohmann::json metrics;            // metrics.json, or null
  std::vector<nlohmann::json> log;   // metrics.jsonl records
  nlohmann::json pr_curves;          // pictures/pr_curves.json, or null
  std::vector<PerFrameRow> per_frame;  // per_frame.csv
  std::vector<HtmlPicture> pictures;
};

struct ModelRecord {
  std::string name;
  std::vector<FoldRecord> folds;
};

struct ReportPage {
  ReportKind kind = ReportKind::cv;
  std::string folder;       // shown in the header
  nlohmann::json report;    // the run's JSON
  std::vector<ModelRecord> models;  // the folds of each model of `report`, by name
  std::vector<std::string> run_pictures;  // data URIs of the run's own pictures (contact sheet)
  int worst_frames = 5;     // k worst test frames by F1 per model
};

// Reads what `dir` holds for a page of that kind; throws naming the file when the run's JSON is
// missing or a file is malformed.
ReportPage read_report_page(const std::string& dir, ReportKind kind);

// One HTML document.
std::string render_report_html(const ReportPage& page);

// An image file (PNG) as a data: URI, scaled down to max_width, as JPEG (overlays are photos).
std::string picture_data_uri(const std::string& path, int max_width = 640);

// Reads, renders and writes dir/report.html atomically.
void write_report_html(const std::string& dir, ReportKind kind);

}  // namespace roadfuse::eval
