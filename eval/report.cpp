#include "eval/report.h"

#include <cmath>
#include <cstdio>
#include <set>
#include <sstream>
#include <stdexcept>

#include "eval/comparison.h"
#include "eval/degenerate.h"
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

std::string bold_if(const std::string& text, bool bold) { return bold ? "**" + text + "**" : text; }

const char* view_title(const std::string& view) {
  return view == "bev" ? "bird's-eye view" : "perspective view";
}

std::string row_label_header(const ReportOptions& options) {
  return options.ablation ? "| Topology | Inputs |" : "| Model |";
}

std::string row_label(const ModelResult& m, const ReportOptions& options, bool degenerate) {
  const std::string mark = degenerate ? " (degenerate)" : "";
  if (options.ablation)
    return "| " + md_escape(m.topology.empty() ? m.name : m.topology) + " | " +
           md_escape(m.inputs) + mark + " |";
  return "| " + md_escape(m.name) + mark + " |";
}

// Per metric, the rows to bold: the highest mean as shown (2 decimals; ties all bold) among the
// rows with scores that are not degenerate; none when fewer than two rows have scores.
std::map<Metric, std::set<size_t>> best_rows(const std::vector<std::map<Metric, Statistic>>& stats,
                                            const std::vector<ModelDegeneracy>& degenerate) {
  std::map<Metric, std::set<size_t>> bold;
  for (Metric metric : report_metrics()) {
    bold[metric];
    int compared = 0;
    std::optional<double> best;
    for (size_t i = 0; i < stats.size(); ++i) {
      const Statistic& s = stats[i].at(metric);
      if (s.count == 0) continue;
      ++compared;
      const double shown = std::stod(percent_text(s.mean));
      if (!degenerate[i].degenerate && (!best || shown > *best)) best = shown;
    }
    if (compared < 2 || !best) continue;
    for (size_t i = 0; i < stats.size(); ++i) {
      const Statistic& s = stats[i].at(metric);
      if (s.count > 0 && !degenerate[i].degenerate && std::stod(percent_text(s.mean)) == *best) bold[metric].insert(i);
    }
  }
  return bold;
}

std::vector<ModelDegeneracy> degeneracy_of(const std::vector<ModelResult>& models,
                                           const std::string& category) {
  std::vector<ModelDegeneracy> out;
  for (const auto& m : models) out.push_back(check_degenerate(m, category));
  return out;
}

std::string model_label(const ModelResult& m, const ReportOptions& options) {
  return options.ablation && !m.topology.empty() ? m.topology + " / " + m.inputs : m.name;
}

// The Table 4.1 shape: one row per model, per metric the mean and the CV. Bold: the highest
// mean of each metric among the models that are not degenerate, when two or more are compared.
void summary_table(std::ostringstream& md, const std::vector<ModelResult>& models,
                   const std::string& view, const std::string& category,
                   const ReportOptions& options, const std::vector<ModelDegeneracy>& degenerate) {
  const auto& metrics = report_metrics();
  std::vector<std::map<Metric, Statistic>> stats(models.size());
  for (size_t i = 0; i < models.size(); ++i)
    for (Metric metric : metrics) stats[i][metric] = fold_statistic(models[i], view, category, metric);
  const std::map<Metric, std::set<size_t>> bold = best_rows(stats, degenerate);
  md << row_label_header(options);
  for (Metric metric : metrics) md << " " << metric_label(metric) << " | " << metric_label(metric) << " CV |";
  md << " folds |\n|" << (options.ablation ? "---|---|" : "---|");
  for (size_t i = 0; i < metrics.size(); ++i) md << "---:|---:|";
  md << "---:|\n";
  for (size_t i = 0; i < models.size(); ++i) {
    const auto& model = models[i];
    md << row_label(model, options, degenerate[i].degenerate);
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
      md << " " << bold_if(percent_text(s.mean), bold.at(metric).count(i) > 0) << " |";
      md << " " << (s.cv ? fixed(*s.cv, 2) : "–") << " |";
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

namespace {

std::vector<PairComparison> report_comparisons(const std::vector<ModelResult>& models,
                                               const ReportOptions& options) {
  if (!options.compare) return {};
  ComparisonOptions c;
  c.category = options.main_category;
  c.bootstrap = options.bootstrap_resamples > 0;
  c.bootstrap_options = options.bootstrap;
  if (c.bootstrap) c.bootstrap_options.resamples = options.bootstrap_resamples;
  return compare_models(models, c);
}

std::string p_value_text(const TestResult& t) {
  if (!t.p_value) return "–";
  if (*t.p_value < 0.0001) return "< 0.0001";
  return fixed(*t.p_value, 4);
}

std::string points(double fraction) { return fixed(fraction * 100.0, 2); }

std::string interval_text(double low, double high) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "[%.2f, %.2f]", low * 100.0, high * 100.0);
  return buf;
}

void comparison_section(std::ostringstream& md, const std::vector<ModelResult>& models,
                        const std::vector<PairComparison>& comparisons, const ReportOptions& options) {
  if (comparisons.empty()) return;
  md << "## Which differences are real: test MaxF, " << options.main_category << ", perspective view\n\n";
  md << "Pairs of models over the folds both have; A is the one with the higher mean, differences "
        "are A - B in MaxF points. The 95 % interval is Student t over the folds (n - 1 degrees of "
        "freedom); A is better than B only where it lies above 0 (**yes**; with one fold, which has no such "
        "interval, where the bootstrap interval does). p-values are two-sided "
        "(paired t-test, Wilcoxon signed-rank). The bootstrap interval resamples the test frames "
        "(pooled MaxF of the frames' counts summed over the folds, "
     << options.bootstrap_resamples << " resamples, seed " << options.bootstrap.seed
     << ") where the folds kept per-frame counts. With n folds the smallest two-sided Wilcoxon p is "
        "2 / 2^n (0.0625 for 5), and among many pairs some intervals exclude 0 by chance "
        "(docs/STATISTICS.md).\n\n";
  md << "| A | B | folds | A - B | 95 % CI | t-test p | Wilcoxon p | bootstrap 95 % CI | A better |\n"
        "|---|---|---:|---:|---:|---:|---:|---:|:---:|\n";
  for (const PairComparison& c : comparisons) {
    const PairedDifference& d = c.difference;
    md << "| " << md_escape(model_label(models[c.a], options)) << " | "
       << md_escape(model_label(models[c.b], options)) << " | " << c.folds.size() << " | " << points(d.mean)
       << " | " << (d.ci_low ? interval_text(*d.ci_low, *d.ci_high) : "–") << " | " << p_value_text(c.t_test)
       << " | " << p_value_text(c.wilcoxon) << " | "
       << (c.bootstrap ? interval_text(c.bootstrap->ci_low, c.bootstrap->ci_high) : "–") << " | "
       << (c.a_better() ? "**yes**" : "no") << " |\n";
  }
  md << "\n";
  // The same verdicts per model, for reading off the ranking.
  std::map<std::size_t, std::vector<std::size_t>> beats;
  for (const PairComparison& c : comparisons)
    if (c.a_better()) beats[c.a].push_back(c.b);
  md << "Better than (95 % interval above 0):\n\n";
  if (beats.empty()) md << "- none: no difference is larger than the noise\n";
  for (std::size_t i = 0; i < models.size(); ++i) {
    auto it = beats.find(i);
    if (it == beats.end()) continue;
    md << "- " << md_escape(model_label(models[i], options)) << ": better than ";
    for (std::size_t k = 0; k < it->second.size(); ++k)
      md << (k ? ", " : "") << md_escape(model_label(models[it->second[k]], options));
    md << "\n";
  }
  md << "\n";
}

std::string markdown(const std::vector<ModelResult>& models, const ReportOptions& options,
                     const std::vector<ModelDegeneracy>& degenerate,
                     const std::vector<PairComparison>& comparisons) {
  std::ostringstream md;
  md << "# " << options.title << "\n\n";
  int scored = 0;
  for (const auto& m : models) scored += m.folds.empty() ? 0 : 1;
  md << "Test-set scores, KITTI devkit metrics (pooled pixels, MaxF threshold), in percent. "
        "Each metric is the mean over folds, with CV = sample std / mean x 100. ";
  if (scored < 2)
    md << "One model, so nothing is compared and nothing is bold.\n\n";
  else
    md << "Bold: the highest mean of each column among the models that are not degenerate.\n\n";
  bool any_degenerate = false;
  for (const auto& d : degenerate) any_degenerate = any_degenerate || d.degenerate;
  if (any_degenerate) {
    md << "Degenerate (a constant answer: never bold):\n\n";
    for (size_t i = 0; i < models.size(); ++i)
      if (degenerate[i].degenerate)
        md << "- " << md_escape(model_label(models[i], options)) << ": " << md_escape(degenerate[i].reason) << "\n";
    md << "\n";
  }
  for (const std::string view : kViews) {
    if (!any_has_view(models, view)) continue;
    md << "## " << options.main_category << ", " << view_title(view) << "\n\n";
    summary_table(md, models, view, options.main_category, options, degenerate);
  }
  comparison_section(md, models, comparisons, options);
  for (const std::string view : kViews) {
    if (!any_has_view(models, view)) continue;
    for (const auto& category : categories_of(models, view)) {
      if (category == options.main_category) continue;
      md << "## " << category << ", " << view_title(view) << "\n\n";
      summary_table(md, models, view, category, options, degenerate);
    }
  }
  md << "## Per fold\n\n";
  for (const auto& model : models) {
    const std::string label = model_label(model, options);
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

std::string tex_escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '_': case '&': case '%': case '#': case '$': case '{': case '}': out += '\\'; out += c; break;
      case '~': out += "\\textasciitilde{}"; break;
      case '^': out += "\\textasciicircum{}"; break;
      case '\\': out += "\\textbackslash{}"; break;
      default: out += c;
    }
  }
  return out;
}

std::string tex(const std::vector<ModelResult>& models, const ReportOptions& options,
                const std::vector<ModelDegeneracy>& degenerate) {
  std::ostringstream tex;
  tex << "% " << options.title << ": test-set scores, mean +- sample std over folds, in percent.\n"
         "% Needs \\usepackage{booktabs}. Bold: the highest mean among the models that are not\n"
         "% degenerate (none with one model); \\dag: degenerate (a constant answer).\n";
  const auto& metrics = report_metrics();
  bool any_degenerate = false;
  for (const auto& d : degenerate) any_degenerate = any_degenerate || d.degenerate;
  for (const std::string view : kViews) {
    if (!any_has_view(models, view)) continue;
    std::vector<std::map<Metric, Statistic>> stats(models.size());
    for (size_t i = 0; i < models.size(); ++i)
      for (Metric metric : metrics) stats[i][metric] = fold_statistic(models[i], view, options.main_category, metric);
    const auto bold = best_rows(stats, degenerate);
    tex << "\\begin{table}[t]\n\\centering\n\\caption{" << tex_escape(options.title) << ": "
        << tex_escape(options.main_category) << ", " << view_title(view)
        << ", mean $\\pm$ std over folds (\\%)}\n";
    tex << "\\begin{tabular}{" << (options.ablation ? "ll" : "l") << std::string(metrics.size(), 'r') << "r}\n";
    tex << "\\toprule\n" << (options.ablation ? "Topology & Inputs" : "Model");
    for (Metric metric : metrics) tex << " & " << metric_label(metric);
    tex << " & Folds \\\\\n\\midrule\n";
    for (size_t i = 0; i < models.size(); ++i) {
      const ModelResult& m = models[i];
      const std::string mark = degenerate[i].degenerate ? "$^\\dag$" : "";
      if (options.ablation)
        tex << tex_escape(m.topology.empty() ? m.name : m.topology) << " & " << tex_escape(m.inputs) << mark;
      else
        tex << tex_escape(m.name) << mark;
      if (!m.error.empty()) {
        tex << " & \\multicolumn{" << metrics.size() << "}{c}{failed} & 0 \\\\\n";
        continue;
      }
      int folds = 0;
      for (Metric metric : metrics) {
        const Statistic& s = stats[i][metric];
        folds = std::max(folds, s.count);
        if (s.count == 0) {
          tex << " & --";
          continue;
        }
        const std::string mean = percent_text(s.mean);
        tex << " & " << (bold.at(metric).count(i) ? "\\textbf{" + mean + "}" : mean) << " $\\pm$ "
            << (s.std ? percent_text(*s.std) : "--");
      }
      tex << " & " << folds << " \\\\\n";
    }
    tex << "\\bottomrule\n\\end{tabular}\n";
    if (any_degenerate) tex << "\\par\\smallskip{\\footnotesize $^\\dag$ degenerate: a constant answer, not ranked.}\n";
    tex << "\\end{table}\n\n";
  }
  return tex.str();
}

nlohmann::json comparisons_json(const std::vector<ModelResult>& models,
                                const std::vector<PairComparison>& comparisons) {
  auto opt = [](const std::optional<double>& v) { return v ? nlohmann::json(*v) : nlohmann::json(nullptr); };
  auto test = [&](const TestResult& t) {
    nlohmann::json j = {{"statistic", nullptr}, {"p", opt(t.p_value)}, {"exact", t.exact}, {"note", t.note}};
    if (t.statistic && std::isfinite(*t.statistic)) j["statistic"] = *t.statistic;
    else if (t.statistic) j["statistic"] = *t.statistic > 0 ? "inf" : "-inf";
    return j;
  };
  nlohmann::json out = nlohmann::json::array();
  for (const PairComparison& c : comparisons) {
    nlohmann::json j;
    j["a"] = models[c.a].name;
    j["b"] = models[c.b].name;
    j["folds"] = c.folds;
    j["mean_difference"] = c.difference.mean;
    j["sd_difference"] = opt(c.difference.sd);
    j["ci95"] = c.difference.ci_low ? nlohmann::json::array({*c.difference.ci_low, *c.difference.ci_high})
                                    : nlohmann::json(nullptr);
    j["t_test"] = test(c.t_test);
    j["wilcoxon"] = test(c.wilcoxon);
    if (c.bootstrap)
      j["bootstrap"] = {{"observed", c.bootstrap->observed},
                        {"ci95", {c.bootstrap->ci_low, c.bootstrap->ci_high}},
                        {"share_at_or_below_zero", c.bootstrap->share_at_or_below_zero},
                        {"resamples", c.bootstrap->resamples},
                        {"frames", c.bootstrap->frames}};
    else
      j["bootstrap"] = nullptr;
    j["a_better"] = c.a_better();
    j["better_by"] = c.better_by();
    out.push_back(std::move(j));
  }
  return out;
}

nlohmann::json json_report(const std::vector<ModelResult>& models, const ReportOptions& options,
                           const std::vector<ModelDegeneracy>& degenerate,
                           const std::vector<PairComparison>& comparisons);

}  // namespace

std::string report_markdown(const std::vector<ModelResult>& models, const ReportOptions& options) {
  return markdown(models, options, degeneracy_of(models, options.main_category),
                  report_comparisons(models, options));
}

std::string report_tex(const std::vector<ModelResult>& models, const ReportOptions& options) {
  return tex(models, options, degeneracy_of(models, options.main_category));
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

namespace {

nlohmann::json json_report(const std::vector<ModelResult>& models, const ReportOptions& options,
                           const std::vector<ModelDegeneracy>& degenerate,
                           const std::vector<PairComparison>& comparisons) {
  nlohmann::json root;
  root["title"] = options.title;
  root["main_category"] = options.main_category;
  root["units"] = "fractions; cv in percent";
  root["models"] = nlohmann::json::array();
  for (size_t i = 0; i < models.size(); ++i) {
    const ModelResult& model = models[i];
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
    jm["degenerate"] = {{"flag", degenerate[i].degenerate},
                        {"folds", degenerate[i].folds},
                        {"reason", degenerate[i].reason}};
    root["models"].push_back(jm);
  }
  root["comparisons"] = comparisons_json(models, comparisons);
  return root;
}

}  // namespace

nlohmann::json report_json(const std::vector<ModelResult>& models, const ReportOptions& options) {
  return json_report(models, options, degeneracy_of(models, options.main_category),
                     report_comparisons(models, options));
}

void write_report(const std::string& dir, const std::vector<ModelResult>& models,
                  const ReportOptions& options, const std::string& stem) {
  const std::string base = dir + "/" + stem;
  const std::vector<ModelDegeneracy> degenerate = degeneracy_of(models, options.main_category);
  const std::vector<PairComparison> comparisons = report_comparisons(models, options);
  std::string md = markdown(models, options, degenerate, comparisons);
  nlohmann::json json = json_report(models, options, degenerate, comparisons);
  if (!options.provenance.is_null()) {
    md += provenance_markdown(options.provenance);
    json["provenance"] = options.provenance;
  }
  if (!options.runs.is_null()) json["runs"] = options.runs;
  nn::write_file_atomic(base + ".md", md);
  nn::write_file_atomic(base + ".csv", report_csv(models));
  nn::write_file_atomic(base + ".json", json.dump(2) + "\n");
  nn::write_file_atomic(base + ".tex", tex(models, options, degenerate));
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
