#include "eval/report.h"

#include <cmath>
#include <cstdio>
#include <set>
#include <sstream>
#include <stdexcept>

#include "eval/format.h"
#include "eval/provenance.h"
#include "nn/atomic_file.h"

namespace roadfuse::eval {

namespace {

const char* const kViews[] = {"perspective", "bev"};

const std::map<std::string, RoadMetrics>& view_of(const FoldResult& fold, const std::string& view) {
  if (view == "perspective") return fold.perspective;
  if (view == "bev") return fold.bev;
  throw std::runtime_error("report: unknown view '" + view + "' (expected perspective or bev)");
}

bool model_has_view(const ModelResult& model, const std::string& view) {
  for (const auto& f : model.folds)
    if (!view_of(f, view).empty()) return true;
  return false;
}

bool any_has_view(const std::vector<ModelResult>& models, const std::string& view) {
  for (const auto& m : models)
    if (model_has_view(m, view)) return true;
  return false;
}

std::vector<std::string> categories_of(const std::vector<ModelResult>& models,
                                       const std::string& view) {
  std::vector<std::string> names;
  for (const auto& m : models)
    for (const auto& f : m.folds)
      for (const auto& [name, metrics] : view_of(f, view)) names.push_back(name);
  return ordered_categories(std::move(names));
}

std::string fixed(double v, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}


std::string md_escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '|') out += "\\|";
    else if (c == '\n') out += ' ';
    else out += c;
  }
  return out;
}

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

std::string bold_if(const std::string& text, bool bold) { return bold ? "**" + text + "**" : text; }

const char* view_title(const std::string& view) {
  return view == "bev" ? "bird's-eye view" : "perspective view";
}

std::string row_label_header(const ReportOptions& options) {
  return options.ablation ? "| Topology | Inputs |" : "| Model |";
}

std::string row_label(const ModelResult& m, const ReportOptions& options) {
  if (options.ablation)
    return "| " + md_escape(m.topology.empty() ? m.name : m.topology) + " | " +
           md_escape(m.inputs) + " |";
  return "| " + md_escape(m.name) + " |";
}

// The Table 4.1 shape: one row per model, per metric the mean and the CV.
void summary_table(std::ostringstream& md, const std::vector<ModelResult>& models,
                   const std::string& view, const std::string& category,
                   const ReportOptions& options) {
  const auto& metrics = report_metrics();
  // Best per column: highest mean, lowest CV, over the rows that have a value.
  std::map<Metric, double> best_mean, best_cv;
  std::vector<std::map<Metric, Statistic>> stats(models.size());
  for (size_t i = 0; i < models.size(); ++i) {
    for (Metric metric : metrics) {
      Statistic s = fold_statistic(models[i], view, category, metric);
      // Compare what the table shows (2 decimals), so equal-looking cells are bold together.
      s.mean = std::stod(percent_text(s.mean)) / 100.0;
      if (s.cv) s.cv = std::stod(fixed(*s.cv, 2));
      stats[i][metric] = s;
      if (s.count == 0) continue;
      if (!best_mean.count(metric) || s.mean > best_mean[metric]) best_mean[metric] = s.mean;
      if (s.cv && (!best_cv.count(metric) || *s.cv < best_cv[metric])) best_cv[metric] = *s.cv;
    }
  }
  md << row_label_header(options);
  for (Metric metric : metrics) md << " " << metric_label(metric) << " | " << metric_label(metric) << " CV |";
  md << " folds |\n|" << (options.ablation ? "---|---|" : "---|");
  for (size_t i = 0; i < metrics.size(); ++i) md << "---:|---:|";
  md << "---:|\n";
  for (size_t i = 0; i < models.size(); ++i) {
    const auto& model = models[i];
    md << row_label(model, options);
    if (!model.error.empty()) {
      md << " failed: " << md_escape(model.error) << " |";
      for (size_t k = 1; k < 2 * metrics.size(); ++k) md << " – |";
      md << " 0 |\n";
      continue;
    }
    int folds = 0;
    for (Metric metric : metrics) {
      const Statistic& s = stats[i][metric];
      folds = std::max(folds, s.count);
      if (s.count == 0) {
        md << " – | – |";
        continue;
      }
      md << " " << bold_if(percent_text(s.mean), s.mean == best_mean[metric]) << " |";
      md << " " << (s.cv ? bold_if(fixed(*s.cv, 2), *s.cv == best_cv[metric]) : "–") << " |";
    }
    md << " " << folds << " |\n";
  }
  md << "\n";
}

void fold_table(std::ostringstream& md, const ModelResult& model, const std::string& view,
                const std::string& category) {
  md << "| Fold | frames | PRE | REC | MaxF | AP | IoU | threshold |\n"
        "|---|---:|---:|---:|---:|---:|---:|---:|\n";
  for (const auto& f : model.folds) {
    const auto& by_cat = view_of(f, view);
    auto it = by_cat.find(category);
    if (it == by_cat.end()) continue;
    const RoadMetrics& m = it->second;
    md << "| " << f.fold << " | " << m.frames;
    for (Metric metric : report_metrics()) md << " | " << percent_text(metric_value(m, metric));
    md << " | " << fixed(m.threshold, 4) << " |\n";
  }
  std::map<Metric, Statistic> stats;
  for (Metric metric : report_metrics()) stats[metric] = fold_statistic(model, view, category, metric);
  md << "| mean | ";
  for (Metric metric : report_metrics()) md << " | " << percent_text(stats[metric].mean);
  md << " | |\n| std | ";
  for (Metric metric : report_metrics())
    md << " | " << (stats[metric].std ? percent_text(*stats[metric].std) : "–");
  md << " | |\n| CV | ";
  for (Metric metric : report_metrics())
    md << " | " << (stats[metric].cv ? fixed(*stats[metric].cv, 2) : "–");
  md << " | |\n\n";
}

nlohmann::json statistic_json(const Statistic& s) {
  nlohmann::json j;
  j["mean"] = s.mean;
  j["std"] = s.std ? nlohmann::json(*s.std) : nlohmann::json(nullptr);
  j["cv"] = s.cv ? nlohmann::json(*s.cv) : nlohmann::json(nullptr);
  j["count"] = s.count;
  return j;
}

template <typename T>
T field(const nlohmann::json& j, const char* key, const std::string& what) {
  if (!j.is_object() || !j.contains(key))
    throw std::runtime_error(what + ": missing field '" + key + "'");
  try {
    return j.at(key).get<T>();
  } catch (const nlohmann::json::exception&) {
    throw std::runtime_error(what + ": field '" + key + "' has the wrong type");
  }
}

}  // namespace

Statistic summarize(const std::vector<double>& values) {
  Statistic s;
  s.count = static_cast<int>(values.size());
  if (values.empty()) return s;
  double sum = 0;
  for (double v : values) sum += v;
  s.mean = sum / values.size();
  if (values.size() >= 2) {
    double squares = 0;
    for (double v : values) squares += (v - s.mean) * (v - s.mean);
    s.std = std::sqrt(squares / (values.size() - 1));
    if (s.mean != 0) s.cv = *s.std / s.mean * 100.0;
  }
  return s;
}

const std::vector<Metric>& report_metrics() {
  static const std::vector<Metric> order = {Metric::precision, Metric::recall, Metric::maxf,
                                            Metric::ap, Metric::iou};
  return order;
}

const char* metric_label(Metric metric) {
  switch (metric) {
    case Metric::precision: return "PRE";
    case Metric::recall: return "REC";
    case Metric::maxf: return "MaxF";
    case Metric::ap: return "AP";
    case Metric::iou: return "IoU";
  }
  return "?";
}

const char* metric_key(Metric metric) {
  switch (metric) {
    case Metric::precision: return "precision";
    case Metric::recall: return "recall";
    case Metric::maxf: return "maxf";
    case Metric::ap: return "ap";
    case Metric::iou: return "iou";
  }
  return "?";
}

double metric_value(const RoadMetrics& m, Metric metric) {
  switch (metric) {
    case Metric::precision: return m.precision;
    case Metric::recall: return m.recall;
    case Metric::maxf: return m.maxf;
    case Metric::ap: return m.ap;
    case Metric::iou: return m.iou;
  }
  return 0;
}

Statistic fold_statistic(const ModelResult& model, const std::string& view,
                         const std::string& category, Metric metric) {
  std::vector<double> values;
  for (const auto& f : model.folds) {
    const auto& by_cat = view_of(f, view);
    auto it = by_cat.find(category);
    if (it != by_cat.end()) values.push_back(metric_value(it->second, metric));
  }
  return summarize(values);
}

std::string report_markdown(const std::vector<ModelResult>& models, const ReportOptions& options) {
  std::ostringstream md;
  md << "# " << options.title << "\n\n";
  md << "Test-set scores, KITTI devkit metrics (pooled pixels, MaxF threshold), in percent. "
        "Each metric is the mean over folds, with CV = sample std / mean x 100. "
        "Best of each column in bold (highest mean, lowest CV).\n\n";
  for (const std::string view : kViews) {
    if (!any_has_view(models, view)) continue;
    md << "## " << options.main_category << ", " << view_title(view) << "\n\n";
    summary_table(md, models, view, options.main_category, options);
  }
  for (const std::string view : kViews) {
    if (!any_has_view(models, view)) continue;
    for (const auto& category : categories_of(models, view)) {
      if (category == options.main_category) continue;
      md << "## " << category << ", " << view_title(view) << "\n\n";
      summary_table(md, models, view, category, options);
    }
  }
  md << "## Per fold\n\n";
  for (const auto& model : models) {
    std::string label = options.ablation && !model.topology.empty()
                            ? model.topology + " / " + model.inputs
                            : model.name;
    if (!model.error.empty()) {
      md << "### " << md_escape(label) << "\n\nfailed: " << md_escape(model.error) << "\n\n";
      continue;
    }
    for (const std::string view : kViews) {
      if (!model_has_view(model, view)) continue;
      for (const auto& category : categories_of({model}, view)) {
        md << "### " << md_escape(label) << ": " << category << ", " << view_title(view) << "\n\n";
        fold_table(md, model, view, category);
      }
    }
  }
  return md.str();
}

std::string report_csv(const std::vector<ModelResult>& models) {
  std::ostringstream csv;
  csv << "model,topology,inputs,view,category,fold,frames,pre_pct,rec_pct,maxf_pct,ap_pct,"
         "iou_pct,fpr_pct,fnr_pct,threshold,tp,fp,fn,tn,error\n";
  auto prefix = [&](const ModelResult& m, const std::string& view, const std::string& category,
                    const std::string& fold) {
    csv << csv_field(m.name) << "," << csv_field(m.topology) << "," << csv_field(m.inputs) << ","
        << view << "," << csv_field(category) << "," << fold << ",";
  };
  for (const auto& model : models) {
    if (!model.error.empty()) {
      prefix(model, "", "", "");
      csv << ",,,,,,,,,,,,," << csv_field(model.error) << "\n";
      continue;
    }
    for (const std::string view : kViews) {
      if (!model_has_view(model, view)) continue;
      for (const auto& category : categories_of({model}, view)) {
        for (const auto& f : model.folds) {
          const auto& by_cat = view_of(f, view);
          auto it = by_cat.find(category);
          if (it == by_cat.end()) continue;
          const RoadMetrics& m = it->second;
          prefix(model, view, category, std::to_string(f.fold));
          csv << m.frames << "," << fixed(m.precision * 100, 6) << "," << fixed(m.recall * 100, 6)
              << "," << fixed(m.maxf * 100, 6) << "," << fixed(m.ap * 100, 6) << ","
              << fixed(m.iou * 100, 6) << "," << fixed(m.fpr * 100, 6) << ","
              << fixed(m.fnr * 100, 6) << "," << fixed(m.threshold, 6) << "," << m.tp << ","
              << m.fp << "," << m.fn << "," << m.tn << ",\n";
        }
        // Summary rows: mean and std in percent points, CV in percent.
        for (const char* row : {"mean", "std", "cv"}) {
          prefix(model, view, category, row);
          csv << ",";
          for (Metric metric : report_metrics()) {
            Statistic s = fold_statistic(model, view, category, metric);
            std::optional<double> v;
            if (std::string(row) == "mean") v = s.mean * 100;
            else if (std::string(row) == "std" && s.std) v = *s.std * 100;
            else if (std::string(row) == "cv") v = s.cv;
            csv << (v ? fixed(*v, 6) : "") << ",";
          }
          csv << ",,,,,,,\n";
        }
      }
    }
  }
  return csv.str();
}

nlohmann::json report_json(const std::vector<ModelResult>& models, const ReportOptions& options) {
  nlohmann::json root;
  root["title"] = options.title;
  root["main_category"] = options.main_category;
  root["units"] = "fractions; cv in percent";
  root["models"] = nlohmann::json::array();
  for (const auto& model : models) {
    nlohmann::json jm;
    jm["name"] = model.name;
    jm["topology"] = model.topology;
    jm["inputs"] = model.inputs;
    jm["error"] = model.error.empty() ? nlohmann::json(nullptr) : nlohmann::json(model.error);
    jm["folds"] = nlohmann::json::array();
    for (const auto& f : model.folds) {
      nlohmann::json jf;
      jf["fold"] = f.fold;
      jf["perspective"] = category_metrics_to_json(f.perspective);
      if (!f.bev.empty()) jf["bev"] = category_metrics_to_json(f.bev);
      jm["folds"].push_back(jf);
    }
    nlohmann::json summary = nlohmann::json::object();
    for (const std::string view : kViews) {
      if (!model_has_view(model, view)) continue;
      for (const auto& category : categories_of({model}, view))
        for (Metric metric : report_metrics())
          summary[view][category][metric_key(metric)] =
              statistic_json(fold_statistic(model, view, category, metric));
    }
    jm["summary"] = summary;
    root["models"].push_back(jm);
  }
  return root;
}

void write_report(const std::string& dir, const std::vector<ModelResult>& models,
                  const ReportOptions& options, const std::string& stem) {
  const std::string base = dir + "/" + stem;
  std::string md = report_markdown(models, options);
  nlohmann::json json = report_json(models, options);
  if (!options.provenance.is_null()) {
    md += provenance_markdown(options.provenance);
    json["provenance"] = options.provenance;
  }
  nn::write_file_atomic(base + ".md", md);
  nn::write_file_atomic(base + ".csv", report_csv(models));
  nn::write_file_atomic(base + ".json", json.dump(2) + "\n");
}

void write_ablation_report(const std::string& dir, const std::vector<ModelResult>& models,
                           std::string title, const nlohmann::json& provenance) {
  ReportOptions options;
  options.title = std::move(title);
  options.ablation = true;
  options.provenance = provenance;
  write_report(dir, models, options, "ablation");
}

nlohmann::json metrics_to_json(const RoadMetrics& m) {
  return {{"maxf", m.maxf},           {"ap", m.ap},
          {"precision", m.precision}, {"recall", m.recall},
          {"fpr", m.fpr},             {"fnr", m.fnr},
          {"iou", m.iou},             {"threshold", m.threshold},
          {"threshold_byte", m.threshold_byte},
          {"tp", m.tp},               {"fp", m.fp},
          {"fn", m.fn},               {"tn", m.tn},
          {"positives", m.positives}, {"negatives", m.negatives},
          {"frames", m.frames}};
}

RoadMetrics metrics_from_json(const nlohmann::json& j, const std::string& what) {
  RoadMetrics m;
  m.maxf = field<double>(j, "maxf", what);
  m.ap = field<double>(j, "ap", what);
  m.precision = field<double>(j, "precision", what);
  m.recall = field<double>(j, "recall", what);
  m.fpr = field<double>(j, "fpr", what);
  m.fnr = field<double>(j, "fnr", what);
  m.iou = field<double>(j, "iou", what);
  m.threshold = field<double>(j, "threshold", what);
  m.threshold_byte = field<int>(j, "threshold_byte", what);
  m.tp = field<int64_t>(j, "tp", what);
  m.fp = field<int64_t>(j, "fp", what);
  m.fn = field<int64_t>(j, "fn", what);
  m.tn = field<int64_t>(j, "tn", what);
  m.positives = field<int64_t>(j, "positives", what);
  m.negatives = field<int64_t>(j, "negatives", what);
  m.frames = field<int64_t>(j, "frames", what);
  return m;
}

nlohmann::json category_metrics_to_json(const std::map<std::string, RoadMetrics>& by_category) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [name, m] : by_category) j[name] = metrics_to_json(m);
  return j;
}

std::map<std::string, RoadMetrics> category_metrics_from_json(const nlohmann::json& j,
                                                              const std::string& what) {
  if (!j.is_object()) throw std::runtime_error(what + ": expected an object of categories");
  std::map<std::string, RoadMetrics> out;
  for (const auto& [name, value] : j.items()) out[name] = metrics_from_json(value, what + "." + name);
  return out;
}

}  // namespace roadfuse::eval
