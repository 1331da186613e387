#include "eval/report_html.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <stdexcept>

#include "eval/metrics.h"
#include "eval/svg.h"
#include "nn/atomic_file.h"

namespace roadfuse::eval {

namespace fs = std::filesystem;
using nlohmann::json;
using svg::escape;
using svg::number;

namespace {

const char* const kViews[] = {"perspective", "bev"};
struct MetricColumn {
  const char* key;
  const char* label;
};
const MetricColumn kMetrics[] = {
    {"precision", "PRE"}, {"recall", "REC"}, {"maxf", "MaxF"}, {"ap", "AP"}, {"iou", "IoU"}};

std::string view_title(const std::string& view) {
  return view == "bev" ? "bird's-eye view" : "perspective view";
}

std::string base64(std::string_view bytes) {
  static const char* const table = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3) {
    const uint32_t v = (static_cast<uint8_t>(bytes[i]) << 16) | (static_cast<uint8_t>(bytes[i + 1]) << 8) |
                       static_cast<uint8_t>(bytes[i + 2]);
    for (int s = 18; s >= 0; s -= 6) out += table[(v >> s) & 63];
  }
  if (i < bytes.size()) {
    uint32_t v = static_cast<uint8_t>(bytes[i]) << 16;
    if (i + 1 < bytes.size()) v |= static_cast<uint8_t>(bytes[i + 1]) << 8;
    out += table[(v >> 18) & 63];
    out += table[(v >> 12) & 63];
    out += i + 1 < bytes.size() ? table[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

json read_json_file(const std::string& path) {
  try {
    return json::parse(nn::read_file(path));
  } catch (const json::exception& e) {
    throw std::runtime_error(path + ": " + e.what());
  }
}

// A number of an object, or nullopt when absent or not a number.
std::optional<double> number_at(const json& j, const std::string& key) {
  if (!j.is_object()) return std::nullopt;
  const auto it = j.find(key);
  if (it == j.end() || !it->is_number()) return std::nullopt;
  return it->get<double>();
}

std::string string_at(const json& j, const std::string& key) {
  if (!j.is_object()) return "";
  const auto it = j.find(key);
  return it != j.end() && it->is_string() ? it->get<std::string>() : "";
}

const json& at_or_null(const json& j, const std::string& key) {
  static const json null;
  if (!j.is_object()) return null;
  const auto it = j.find(key);
  return it == j.end() ? null : *it;
}

std::string pct(double fraction, int decimals = 2) { return number(fraction * 100.0, decimals); }

std::string category_of(const std::string& frame) {
  const std::size_t underscore = frame.find('_');
  return underscore == std::string::npos ? frame : frame.substr(0, underscore);
}

std::vector<std::string> split_csv_line(const std::string& line) {
  std::vector<std::string> out(1);
  bool quoted = false;
  for (std::size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
        out.back() += '"';
        ++i;
      } else if (c == '"') {
        quoted = false;
      } else {
        out.back() += c;
      }
    } else if (c == '"') {
      quoted = true;
    } else if (c == ',') {
      out.emplace_back();
    } else if (c != '\r') {
      out.back() += c;
    }
  }
  return out;
}

// per_frame.csv: frame, category, view and the frame's F1, precision and recall, in percent
// (f1_pct, precision_pct, recall_pct, as eval/per_frame.h writes them) or as fractions (f1,
// precision, recall).
std::vector<PerFrameRow> read_per_frame(const std::string& path) {
  std::istringstream in(nn::read_file(path));
  std::string line;
  if (!std::getline(in, line)) return {};
  const std::vector<std::string> header = split_csv_line(line);
  std::map<std::string, std::size_t> column;
  for (std::size_t i = 0; i < header.size(); ++i) column[header[i]] = i;
  const bool percent = column.count("f1_pct") > 0;
  const char* const f1 = percent ? "f1_pct" : "f1";
  const char* const precision = percent ? "precision_pct" : "precision";
  const char* const recall = percent ? "recall_pct" : "recall";
  for (const char* name : {"frame", "category", "view", f1, precision, recall})
    if (!column.count(name))
      throw std::runtime_error(path + ": the header has no column '" + name +
                               "' (expected frame, category, view and f1_pct, precision_pct, recall_pct)");
  std::vector<PerFrameRow> out;
  int number_of_line = 1;
  while (std::getline(in, line)) {
    ++number_of_line;
    if (line.empty() || line == "\r") continue;
    const std::vector<std::string> cells = split_csv_line(line);
    auto cell = [&](const char* name) -> const std::string& {
      const std::size_t i = column.at(name);
      if (i >= cells.size())
        throw std::runtime_error(path + ": line " + std::to_string(number_of_line) + ": no field '" + name + "'");
      return cells[i];
    };
    auto value = [&](const char* name) {
      try {
        std::size_t used = 0;
        const double v = std::stod(cell(name), &used);
        if (used != cell(name).size()) throw std::invalid_argument(name);
        return percent ? v / 100.0 : v;
      } catch (const std::logic_error&) {
        throw std::runtime_error(path + ": line " + std::to_string(number_of_line) + ": field '" + name +
                                 "' is not a number: '" + cell(name) + "'");
      }
    };
    out.push_back({cell("frame"), cell("category"), cell("view"), value(f1), value(precision), value(recall)});
  }
  return out;
}

FoldRecord read_fold(const fs::path& dir, int fold) {
  FoldRecord f;
  f.fold = fold;
  if (fs::exists(dir / "metrics.json")) f.metrics = read_json_file((dir / "metrics.json").string());
  if (fs::exists(dir / "metrics.jsonl")) {
    std::istringstream in(nn::read_file((dir / "metrics.jsonl").string()));
    std::string line;
    int number_of_line = 0;
    while (std::getline(in, line)) {
      ++number_of_line;
      if (line.empty()) continue;
      try {
        f.log.push_back(json::parse(line));
      } catch (const json::exception& e) {
        throw std::runtime_error((dir / "metrics.jsonl").string() + ": line " + std::to_string(number_of_line) +
                                 ": " + e.what());
      }
    }
  }
  const fs::path pictures = dir / "pictures";
  if (fs::exists(pictures / "pr_curves.json")) f.pr_curves = read_json_file((pictures / "pr_curves.json").string());
  if (fs::exists(dir / "per_frame.csv")) f.per_frame = read_per_frame((dir / "per_frame.csv").string());
  if (fs::is_directory(pictures)) {
    std::vector<fs::path> files;
    for (const auto& entry : fs::directory_iterator(pictures)) files.push_back(entry.path());
    std::sort(files.begin(), files.end());
    for (const fs::path& p : files) {
      const std::string name = p.filename().string();
      for (const char* kind : {"overlay", "gates"}) {
        const std::string suffix = std::string("_") + kind + ".png";
        if (name.size() > suffix.size() && name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0) {
          const std::string frame = name.substr(0, name.size() - suffix.size());
          f.pictures.push_back({frame, category_of(frame), kind, picture_data_uri(p.string())});
        }
      }
    }
  }
  return f;
}

// ---------------------------------------------------------------------------------------------
// Page parts

const char* const kStyle = R"CSS(
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,Helvetica,Arial,sans-serif;margin:0;color:#222;background:#f7f8fa}
header{background:#24323f;color:#fff;padding:14px 24px}
header h1{margin:0;font-size:22px;font-weight:600}
header p{margin:4px 0 0;color:#cfd8e3;font-size:13px}
nav{padding:8px 24px;background:#eef2f6;border-bottom:1px solid #d8dee6;font-size:14px;position:sticky;top:0;z-index:1}
nav a{margin-right:16px;color:#1f4e79;text-decoration:none}
main{padding:4px 24px 48px}
h2{font-size:19px;border-bottom:2px solid #d8dee6;padding-bottom:4px;margin-top:28px}
h3{font-size:15px;margin:18px 0 6px}
h4{font-size:13px;margin:10px 0 4px;color:#444}
table{border-collapse:collapse;font-size:13px;background:#fff;margin:4px 0 10px}
th,td{border:1px solid #d8dee6;padding:4px 8px;text-align:right;white-space:nowrap}
th{background:#eef2f6;font-weight:600}
th.l,td.l{text-align:left}
th[colspan]{text-align:center}
table.sortable th{cursor:pointer;user-select:none}
table.sortable th:hover{background:#dde5ee}
table.sortable th[aria-sort=descending]::after{content:" \25BC";font-size:10px}
table.sortable th[aria-sort=ascending]::after{content:" \25B2";font-size:10px}
.pm{color:#777;font-size:11px}
.best{font-weight:700}
tr.degenerate td{background:#fcf3e3;color:#7a5b1e}
tr.failed td{color:#a33}
.badge{display:inline-block;padding:0 6px;border-radius:8px;font-size:11px;background:#f0ad4e;color:#000;margin-left:6px}
.sig{color:#a33;font-weight:700}
.charts{display:flex;flex-wrap:wrap;gap:12px;align-items:flex-start}
svg.chart{background:#fff;border:1px solid #d8dee6}
svg .grid{stroke:#e8e8e8;stroke-width:1}
.gallery{display:flex;flex-wrap:wrap;gap:10px}
figure{margin:0;background:#fff;border:1px solid #d8dee6;padding:4px;max-width:660px}
figure img{display:block;max-width:100%;height:auto}
figcaption{font-size:12px;color:#555;padding:3px 2px 0}
.key{font-size:13px;margin:6px 0}
.key span{display:inline-block;width:12px;height:12px;vertical-align:-1px;margin:0 5px 0 12px;border:1px solid #999}
.note{font-size:13px;color:#555;max-width:1000px}
td.heat{text-align:center;min-width:42px}
td.heat .pm{color:inherit;opacity:.8}
td.na{background:#eee;color:#888;text-align:center}
img.thumb{height:56px;display:block}
dl.prov{display:grid;grid-template-columns:max-content 1fr;gap:3px 16px;font-size:13px;background:#fff;border:1px solid #d8dee6;padding:8px 12px;max-width:1000px}
dl.prov dt{color:#555}
dl.prov dd{margin:0;font-family:ui-monospace,Menlo,Consolas,monospace;word-break:break-all}
details>summary{cursor:pointer;font-weight:600;margin:8px 0}
)CSS";

// First in <body>: counts script errors, unhandled rejections and console errors, and failed
// loads of any element (the capture phase sees them), so a test can read them from the DOM.
const char* const kScriptTop = R"JS(<script>
window.pageErrors = [];
window.addEventListener('error', function (e) {
  window.pageErrors.push(e.message ? String(e.message) : 'failed to load ' + (e.target && (e.target.src || e.target.href || e.target.tagName)));
}, true);
window.addEventListener('unhandledrejection', function (e) { window.pageErrors.push('unhandled rejection: ' + e.reason); });
(function () {
  var original = console.error;
  console.error = function () {
    window.pageErrors.push(Array.prototype.join.call(arguments, ' '));
    return original.apply(console, arguments);
  };
})();
</script>
)JS";

// Last in <body>: click a column header to sort its table (numbers by data-v, best first on the
// first click), and the page's self-check: its errors and every resource it loaded go into
// #page-check (tests/cli/report_html.sh reads them).
const char* const kScriptBottom = R"JS(<script>
(function () {
  function key(cell) {
    if (!cell) return {n: -Infinity};
    var v = cell.getAttribute('data-v');
    if (v !== null && v !== '' && !isNaN(Number(v))) return {n: Number(v)};
    return {s: cell.textContent.trim().toLowerCase()};
  }
  function compare(x, y) {
    if (x.n !== undefined && y.n !== undefined) return x.n - y.n;
    if (x.n !== undefined) return 1;
    if (y.n !== undefined) return -1;
    return x.s < y.s ? -1 : x.s > y.s ? 1 : 0;
  }
  var tables = document.querySelectorAll('table.sortable');
  Array.prototype.forEach.call(tables, function (table) {
    if (!table.tHead || !table.tBodies.length) return;
    var heads = table.tHead.rows[0].cells;
    Array.prototype.forEach.call(heads, function (th, column) {
      th.addEventListener('click', function () {
        var descending = th.getAttribute('aria-sort') !== 'descending';
        Array.prototype.forEach.call(heads, function (h) { h.removeAttribute('aria-sort'); });
        th.setAttribute('aria-sort', descending ? 'descending' : 'ascending');
        var body = table.tBodies[0];
        var rows = Array.prototype.slice.call(body.rows);
        rows.sort(function (a, b) {
          var c = compare(key(a.cells[column]), key(b.cells[column]));
          return descending ? -c : c;
        });
        rows.forEach(function (r) { body.appendChild(r); });
      });
    });
  });
})();
window.addEventListener('load', function () {
  var check = document.getElementById('page-check');
  var loaded = performance.getEntriesByType('resource').map(function (r) { return r.name; });
  check.setAttribute('data-errors', String(window.pageErrors.length));
  check.setAttribute('data-resources', String(loaded.length));
  check.textContent = window.pageErrors.concat(loaded).join('\n');
});
</script>
)JS";

struct Section {
  std::string id, title, html;
};

// mean ± std of a summary statistic ({"mean", "std", ...}), in percent.
std::string mean_pm(const json& stat) {
  const std::optional<double> mean = number_at(stat, "mean"), sd = number_at(stat, "std");
  if (!mean) return "–";
  std::string s = pct(*mean);
  s += sd ? " <span class=\"pm\">± " + pct(*sd) + "</span>" : " <span class=\"pm\">± –</span>";
  return s;
}

bool is_degenerate(const json& model) {
  const json& d = at_or_null(model, "degenerate");
  return d.is_object() && d.value("flag", false);
}

std::string degenerate_badge(const json& model) {
  if (!is_degenerate(model)) return "";
  const std::string reason = string_at(at_or_null(model, "degenerate"), "reason");
  return "<span class=\"badge\" title=\"" + escape(reason) + "\">degenerate</span>";
}

bool has_error(const json& model) {
  const json& e = at_or_null(model, "error");
  return e.is_string() && !e.get<std::string>().empty();
}

std::string model_name(const json& model) { return string_at(model, "name"); }

// The row label of an ablation: "topology / inputs"; of a cv: the name.
std::string model_label(const json& model, bool ablation) {
  const std::string topology = string_at(model, "topology"), inputs = string_at(model, "inputs");
  if (ablation && !topology.empty()) return topology + " / " + inputs;
  return model_name(model);
}

std::vector<std::string> summary_views(const json& models) {
  std::vector<std::string> out;
  for (const char* view : kViews)
    for (const json& m : models)
      if (at_or_null(at_or_null(m, "summary"), view).is_object()) {
        out.push_back(view);
        break;
      }
  return out;
}

std::vector<std::string> summary_categories(const json& models, const std::string& view,
                                            const std::string& main_category) {
  std::vector<std::string> names;
  for (const json& m : models) {
    const json& v = at_or_null(at_or_null(m, "summary"), view);
    if (v.is_object())
      for (const auto& item : v.items()) names.push_back(item.key());
  }
  std::sort(names.begin(), names.end());
  names.erase(std::unique(names.begin(), names.end()), names.end());
  names = ordered_categories(names);
  const auto main = std::find(names.begin(), names.end(), main_category);
  if (main != names.end()) std::rotate(names.begin(), main, main + 1);
  return names;
}

// The shown value (percent, 2 decimals) of a model's mean, for "best" among equal-looking cells.
std::optional<double> shown_mean(const json& model, const std::string& view, const std::string& category,
                                 const std::string& metric) {
  const json& stat = at_or_null(at_or_null(at_or_null(at_or_null(model, "summary"), view), category), metric);
  const std::optional<double> mean = number_at(stat, "mean");
  if (!mean || number_at(stat, "count").value_or(1) == 0) return std::nullopt;
  return std::stod(pct(*mean));
}

void summary_table(std::ostringstream& out, const json& models, const std::string& view,
                   const std::string& category, bool ablation) {
  std::map<std::string, double> best;
  for (const json& m : models) {
    if (has_error(m) || is_degenerate(m)) continue;
    for (const MetricColumn& c : kMetrics)
      if (const auto v = shown_mean(m, view, category, c.key); v && (!best.count(c.key) || *v > best[c.key]))
        best[c.key] = *v;
  }
  out << "<table class=\"sortable summary\" data-view=\"" << view << "\" data-category=\"" << escape(category)
      << "\"><thead><tr>";
  if (ablation) out << "<th class=\"l\">Topology</th><th class=\"l\">Inputs</th>";
  else out << "<th class=\"l\">Model</th>";
  for (const MetricColumn& c : kMetrics) out << "<th>" << c.label << "</th>";
  out << "<th>folds</th></tr></thead><tbody>";
  std::vector<std::string> notes;
  for (const json& m : models) {
    const bool failed = has_error(m), degenerate = is_degenerate(m);
    out << "<tr" << (failed ? " class=\"failed\"" : degenerate ? " class=\"degenerate\"" : "") << ">";
    if (ablation)
      out << "<td class=\"l\" title=\"" << escape(model_name(m)) << "\">" << escape(string_at(m, "topology"))
          << "</td><td class=\"l\">" << escape(string_at(m, "inputs")) << degenerate_badge(m) << "</td>";
    else
      out << "<td class=\"l\">" << escape(model_name(m)) << degenerate_badge(m) << "</td>";
    int folds = 0;
    for (const MetricColumn& c : kMetrics) {
      const json& stat =
          at_or_null(at_or_null(at_or_null(at_or_null(m, "summary"), view), category), c.key);
      const std::optional<double> mean = number_at(stat, "mean");
      folds = std::max(folds, static_cast<int>(number_at(stat, "count").value_or(0)));
      if (failed || !mean) {
        out << "<td data-v=\"\">" << (failed ? "failed" : "–") << "</td>";
        continue;
      }
      const auto shown = shown_mean(m, view, category, c.key);
      const bool bold = !degenerate && shown && best.count(c.key) && *shown == best[c.key];
      out << "<td data-v=\"" << number(*mean, 6) << "\"" << (bold ? " class=\"best\"" : "") << ">"
          << mean_pm(stat) << "</td>";
    }
    out << "<td data-v=\"" << folds << "\">" << folds << "</td></tr>";
    if (failed) notes.push_back(escape(model_label(m, ablation)) + " failed: " + escape(string_at(m, "error")));
    if (degenerate)
      notes.push_back(escape(model_label(m, ablation)) +
                      " is degenerate: " + escape(string_at(at_or_null(m, "degenerate"), "reason")));
  }
  out << "</tbody></table>";
  for (const std::string& n : notes) out << "<p class=\"note\">" << n << "</p>";
}

// One model (a cv): per view one table, a row per category.
void category_table(std::ostringstream& out, const json& model, const std::string& view,
                    const std::vector<std::string>& categories) {
  out << "<table class=\"sortable summary\" data-view=\"" << view << "\"><thead><tr><th class=\"l\">Category</th>";
  for (const MetricColumn& c : kMetrics) out << "<th>" << c.label << "</th>";
  out << "<th>folds</th></tr></thead><tbody>";
  for (const std::string& category : categories) {
    out << "<tr><td class=\"l\">" << escape(category) << "</td>";
    int folds = 0;
    for (const MetricColumn& c : kMetrics) {
      const json& stat =
          at_or_null(at_or_null(at_or_null(at_or_null(model, "summary"), view), category), c.key);
      const std::optional<double> mean = number_at(stat, "mean");
      folds = std::max(folds, static_cast<int>(number_at(stat, "count").value_or(0)));
      out << "<td data-v=\"" << (mean ? number(*mean, 6) : "") << "\">" << mean_pm(stat) << "</td>";
    }
    out << "<td data-v=\"" << folds << "\">" << folds << "</td></tr>";
  }
  out << "</tbody></table>";
}

Section summary_section(const ReportPage& page) {
  const json& models = at_or_null(page.report, "models");
  const bool ablation = page.kind == ReportKind::ablation;
  const std::string main_category = page.report.value("main_category", std::string("all"));
  std::ostringstream out;
  const bool one = models.is_array() && models.size() == 1 && !has_error(models[0]);
  out << "<p class=\"note\">Test-set scores with the KITTI devkit's metrics (pooled pixels, at the MaxF "
         "threshold), in percent: the mean over folds ± the sample standard deviation. Click a column "
         "header to sort."
      << (one ? "" : " Bold: the best mean of a column among the models that are not degenerate.") << "</p>";
  if (one) {
    const json& m = models[0];
    if (is_degenerate(m))
      out << "<p class=\"note\">" << escape(model_name(m)) << degenerate_badge(m) << " "
          << escape(string_at(at_or_null(m, "degenerate"), "reason")) << "</p>";
  }
  for (const std::string& view : summary_views(models)) {
    const std::vector<std::string> categories = summary_categories(models, view, main_category);
    if (one) {
      out << "<h3>" << escape(model_name(models[0])) << ", " << view_title(view) << "</h3>";
      category_table(out, models[0], view, categories);
      continue;
    }
    for (const std::string& category : categories) {
      out << "<h3>" << escape(category) << ", " << view_title(view) << "</h3>";
      summary_table(out, models, view, category, ablation);
    }
  }
  return {"summary", "Summary", out.str()};
}

// The folds' test MaxF of a model (percent), in `view` and `category`.
std::vector<double> fold_maxf(const json& model, const std::string& view, const std::string& category) {
  std::vector<double> out;
  const json& folds = at_or_null(model, "folds");
  if (!folds.is_array()) return out;
  for (const json& f : folds)
    if (const auto v = number_at(at_or_null(at_or_null(f, view), category), "maxf")) out.push_back(*v * 100.0);
  return out;
}

Section fold_spread_section(const ReportPage& page) {
  const json& models = at_or_null(page.report, "models");
  const std::string main_category = page.report.value("main_category", std::string("all"));
  const bool ablation = page.kind == ReportKind::ablation;
  std::ostringstream out;
  out << "<div class=\"charts\">";
  for (const std::string& view : summary_views(models)) {
    std::vector<std::string> labels;
    std::vector<std::vector<double>> values;
    for (const json& m : models) {
      if (has_error(m)) continue;
      labels.push_back(model_label(m, ablation));
      values.push_back(fold_maxf(m, view, main_category));
    }
    svg::StripChart chart;
    chart.title = "Test MaxF per fold, " + main_category + ", " + view_title(view);
    chart.y_label = "MaxF (%)";
    chart.width = std::max(420, 90 + 70 * static_cast<int>(labels.size()));
    chart.height = ablation ? 360 : 300;
    out << svg::strip_chart(labels, values, chart);
  }
  out << "</div><p class=\"note\">Dots: the folds; red bar: their mean.</p>";
  return {"folds", "MaxF per fold", out.str()};
}

// ---------------------------------------------------------------------------------------------
// Ablation: topology x inputs

// One pairwise comparison of ablation.json's "comparisons" (eval/comparison.h): a against b, A - B
// of the fold-wise test MaxF with its 95 % interval, the paired t and Wilcoxon p-values, and the
// paired bootstrap of the pooled MaxF over test frames. Read from the report's layout
// ("mean_difference", "ci95": [lo, hi], "t_test": {"p"}, "wilcoxon": {"p"}, "bootstrap",
// "a_better") or a flat one ("mean_diff", "ci_low", "ci_high", "p_t", "p_wilcoxon", "significant").
struct Comparison {
  std::string a, b, view;
  std::optional<double> difference, low, high, p_t, p_wilcoxon;
  std::optional<double> bootstrap, bootstrap_low, bootstrap_high;
  bool significant = false;
};

std::optional<double> element(const json& array, std::size_t i) {
  if (!array.is_array() || array.size() <= i || !array[i].is_number()) return std::nullopt;
  return array[i].get<double>();
}

std::vector<Comparison> read_comparisons(const json& comparisons) {
  std::vector<Comparison> out;
  if (!comparisons.is_array()) return out;
  for (const json& j : comparisons) {
    if (!j.is_object()) continue;
    Comparison c;
    c.a = string_at(j, "a");
    c.b = string_at(j, "b");
    c.view = string_at(j, "view");
    c.difference = j.contains("mean_difference") ? number_at(j, "mean_difference") : number_at(j, "mean_diff");
    c.low = j.contains("ci95") ? element(j.at("ci95"), 0) : number_at(j, "ci_low");
    c.high = j.contains("ci95") ? element(j.at("ci95"), 1) : number_at(j, "ci_high");
    c.p_t = j.contains("t_test") ? number_at(j.at("t_test"), "p") : number_at(j, "p_t");
    c.p_wilcoxon = j.contains("wilcoxon") ? number_at(j.at("wilcoxon"), "p") : number_at(j, "p_wilcoxon");
    const json& boot = at_or_null(j, "bootstrap");
    c.bootstrap = number_at(boot, "observed");
    c.bootstrap_low = element(at_or_null(boot, "ci95"), 0);
    c.bootstrap_high = element(at_or_null(boot, "ci95"), 1);
    const json& flag = j.contains("a_better") ? j.at("a_better") : at_or_null(j, "significant");
    c.significant = flag.is_boolean() && flag.get<bool>();
    out.push_back(std::move(c));
  }
  return out;
}

// The comparison of two models, either order; null when there is none.
const Comparison* find_comparison(const std::vector<Comparison>& comparisons, const std::string& a,
                                  const std::string& b) {
  for (const Comparison& c : comparisons) {
    if (!c.view.empty() && c.view != "perspective") continue;
    if ((c.a == a && c.b == b) || (c.a == b && c.b == a)) return &c;
  }
  return nullptr;
}

std::string p_text(const std::optional<double>& p) {
  if (!p) return "–";
  char buf[32];
  std::snprintf(buf, sizeof buf, *p < 0.001 ? "%.1e" : "%.3f", *p);
  return buf;
}

std::string interval_text(const std::optional<double>& low, const std::optional<double>& high) {
  return low && high ? "[" + pct(*low) + ", " + pct(*high) + "]" : "–";
}

std::string sort_value(const std::optional<double>& v) { return v ? number(*v, 8) : ""; }

// The paired comparisons (eval/comparison.h) as a sortable table, "" without any.
std::string comparisons_table(const std::vector<Comparison>& comparisons) {
  std::ostringstream out;
  if (!comparisons.empty()) {
    const bool has_view = std::any_of(comparisons.begin(), comparisons.end(),
                                      [](const Comparison& c) { return !c.view.empty(); });
    const bool has_bootstrap = std::any_of(comparisons.begin(), comparisons.end(),
                                           [](const Comparison& c) { return c.bootstrap.has_value(); });
    out << "<h3>Paired comparisons across folds (test MaxF)</h3>"
           "<table class=\"sortable comparisons\"><thead><tr><th class=\"l\">A</th><th class=\"l\">B</th>";
    if (has_view) out << "<th class=\"l\">view</th>";
    out << "<th>A − B (pp)</th><th>95 % CI (pp)</th><th>p (paired t)</th><th>p (Wilcoxon)</th>";
    if (has_bootstrap) out << "<th>pooled A − B (pp)</th><th>bootstrap 95 % CI (pp)</th>";
    out << "<th class=\"l\">A better</th></tr></thead><tbody>";
    for (const Comparison& c : comparisons) {
      out << "<tr><td class=\"l\">" << escape(c.a) << "</td><td class=\"l\">" << escape(c.b) << "</td>";
      if (has_view) out << "<td class=\"l\">" << escape(c.view) << "</td>";
      out << "<td data-v=\"" << sort_value(c.difference) << "\">" << (c.difference ? pct(*c.difference) : "–")
          << "</td><td data-v=\"" << sort_value(c.low) << "\">" << interval_text(c.low, c.high) << "</td>"
          << "<td data-v=\"" << sort_value(c.p_t) << "\">" << p_text(c.p_t) << "</td>"
          << "<td data-v=\"" << sort_value(c.p_wilcoxon) << "\">" << p_text(c.p_wilcoxon) << "</td>";
      if (has_bootstrap)
        out << "<td data-v=\"" << sort_value(c.bootstrap) << "\">" << (c.bootstrap ? pct(*c.bootstrap) : "–")
            << "</td><td data-v=\"" << sort_value(c.bootstrap_low) << "\">"
            << interval_text(c.bootstrap_low, c.bootstrap_high) << "</td>";
      out << "<td class=\"l\">" << (c.significant ? "<span class=\"sig\">yes</span>" : "no") << "</td></tr>";
    }
    out << "</tbody></table><p class=\"note\">A − B: the mean over folds of the paired difference of test "
           "MaxF, with its 95 % confidence interval (t, n − 1 degrees of freedom); \"A better\" where the "
           "interval excludes 0. Pooled: the MaxF of all test frames pooled, with the interval of a paired "
           "bootstrap over frames (docs/STATISTICS.md).</p>";
  }
  return out.str();
}

Section ablation_section(const ReportPage& page) {
  const json& models = at_or_null(page.report, "models");
  const std::vector<Comparison> comparisons = read_comparisons(at_or_null(page.report, "comparisons"));
  const std::string main_category = page.report.value("main_category", std::string("all"));
  std::vector<std::string> topologies, inputs;
  for (const json& m : models) {
    const std::string t = string_at(m, "topology"), i = string_at(m, "inputs");
    if (std::find(topologies.begin(), topologies.end(), t) == topologies.end()) topologies.push_back(t);
    if (std::find(inputs.begin(), inputs.end(), i) == inputs.end()) inputs.push_back(i);
  }
  std::ostringstream out;
  for (const std::string& view : summary_views(models)) {
    // The best model: the highest shown mean among the models that are neither failed nor degenerate.
    std::string best_name;
    double best = -1, lo = INFINITY, hi = -INFINITY;
    for (const json& m : models) {
      if (has_error(m)) continue;
      const auto v = shown_mean(m, view, main_category, "maxf");
      if (!v) continue;
      lo = std::min(lo, *v);
      hi = std::max(hi, *v);
      if (!is_degenerate(m) && *v > best) {
        best = *v;
        best_name = model_name(m);
      }
    }
    out << "<h3>Test MaxF, " << escape(main_category) << ", " << view_title(view) << "</h3>";
    out << "<table class=\"matrix\"><thead><tr><th class=\"l\">topology \\ inputs</th>";
    for (const std::string& i : inputs) out << "<th>" << escape(i) << "</th>";
    out << "</tr></thead><tbody>";
    bool any_mark = false;
    for (const std::string& t : topologies) {
      out << "<tr><th class=\"l\">" << escape(t) << "</th>";
      for (const std::string& i : inputs) {
        const json* cell = nullptr;
        for (const json& m : models)
          if (string_at(m, "topology") == t && string_at(m, "inputs") == i) cell = &m;
        if (!cell) {
          out << "<td class=\"na\"></td>";
          continue;
        }
        if (has_error(*cell)) {
          out << "<td class=\"na\" title=\"" << escape(string_at(*cell, "error")) << "\">failed</td>";
          continue;
        }
        const json& stat =
            at_or_null(at_or_null(at_or_null(at_or_null(*cell, "summary"), view), main_category), "maxf");
        const auto v = shown_mean(*cell, view, main_category, "maxf");
        if (!v) {
          out << "<td class=\"na\">–</td>";
          continue;
        }
        const std::string bg = svg::sequential(hi > lo ? 0.15 + 0.7 * (*v - lo) / (hi - lo) : 0.5);
        std::string mark;
        if (model_name(*cell) != best_name && view == "perspective")
          if (const Comparison* c = find_comparison(comparisons, best_name, model_name(*cell))) {
            any_mark = true;
            const bool significant = c->significant;
            mark = significant ? " <span class=\"sig\" title=\"below the best by more than fold noise\">▼</span>"
                               : " <span title=\"not distinguishable from the best\">≈</span>";
          }
        out << "<td class=\"heat" << (model_name(*cell) == best_name ? " best" : "") << "\" style=\"background:"
            << bg << ";color:" << svg::readable_on(bg) << "\" title=\"" << escape(model_name(*cell)) << "\">"
            << mean_pm(stat) << mark << degenerate_badge(*cell) << "</td>";
      }
      out << "</tr>";
    }
    out << "</tbody></table>";
    out << "<p class=\"note\">Mean over folds ± std, darker is higher. Bold: the best model that is not "
           "degenerate.";
    if (any_mark)
      out << " ▼: below the best by more than fold noise (the 95 % interval of the paired difference "
             "excludes 0); ≈: not distinguishable from the best.";
    out << "</p>";
  }
  out << comparisons_table(comparisons);
  return {"ablation", "Topology × inputs", out.str()};
}

// `roadfuse compare`: which runs are better than which, then the table of every pair.
Section compare_section(const ReportPage& page) {
  const std::vector<Comparison> comparisons = read_comparisons(at_or_null(page.report, "comparisons"));
  if (comparisons.empty()) return {"comparisons", "Which differences are real", ""};
  std::ostringstream out;
  std::vector<std::string> better;
  for (const Comparison& c : comparisons)
    if (c.significant && (c.view.empty() || c.view == "perspective"))
      better.push_back("<li>" + escape(c.a) + " is better than " + escape(c.b) + " by " +
                       (c.difference ? pct(*c.difference) : std::string("–")) + " pp (95 % CI " +
                       interval_text(c.low, c.high) + ")</li>");
  if (better.empty())
    out << "<p class=\"note\">No difference of test MaxF between these runs is larger than fold noise (every "
           "95 % interval of a paired difference includes 0).</p>";
  else
  {
    out << "<ul class=\"better\">";
    for (const std::string& b : better) out << b;
    out << "</ul>";
  }
  out << comparisons_table(comparisons);
  return {"comparisons", "Which differences are real", out.str()};
}

// ---------------------------------------------------------------------------------------------
// Learning curves

std::string loss_name(const json& metrics) {
  // train.loss is the loss's name ("bce", "dice", "bce_dice"), train.pos_weight BCE's weight of
  // road pixels.
  const json& train = at_or_null(at_or_null(metrics, "config"), "train");
  const std::string kind = string_at(train, "loss");
  std::string name = kind == "bce" ? "BCE" : kind == "dice" ? "Dice" : kind == "bce_dice" ? "BCE + Dice" : kind;
  if (name.empty()) return "loss";
  name += " loss";
  const std::optional<double> pos_weight = number_at(train, "pos_weight");
  if (kind != "dice" && pos_weight && *pos_weight > 0 && *pos_weight != 1) {
    std::ostringstream w;
    w << *pos_weight;
    name += ", pos_weight " + w.str();
  }
  return name;
}

// The chosen epoch (1-based, as the log numbers epochs): metrics.json's best_epoch (0-based)
// + 1, or the first epoch of the highest validation MaxF.
std::optional<int> chosen_epoch(const FoldRecord& f) {
  if (const auto best = number_at(f.metrics, "best_epoch"); best && *best >= 0) return static_cast<int>(*best) + 1;
  std::optional<int> epoch;
  double best_maxf = -1;
  for (const json& r : f.log)
    if (string_at(r, "kind") == "epoch")
      if (const auto v = number_at(r, "val_maxf"); v && *v > best_maxf) {
        best_maxf = *v;
        epoch = static_cast<int>(number_at(r, "epoch").value_or(0));
      }
  return epoch;
}

std::string learning_curves(const ModelRecord& model) {
  std::vector<svg::Series> loss, maxf;
  std::string loss_label = "loss";
  for (std::size_t i = 0; i < model.folds.size(); ++i) {
    const FoldRecord& f = model.folds[i];
    if (f.log.empty()) continue;
    if (!f.metrics.is_null()) loss_label = loss_name(f.metrics);
    const std::string colour = svg::palette(i);
    const std::string fold = "fold " + std::to_string(f.fold);
    // Each epoch's last step, so a step's x is its fraction of the way through its epoch.
    std::map<int, double> epoch_end;
    for (const json& r : f.log)
      if (string_at(r, "kind") == "epoch")
        epoch_end[static_cast<int>(number_at(r, "epoch").value_or(0))] = number_at(r, "step").value_or(0);
    svg::Series train{fold + " train", colour, {}, false, {}, ""};
    svg::Series val_loss{fold + " validation", colour, {}, true, {}, ""};
    svg::Series val_maxf{fold, colour, {}, false, {}, ""};
    const std::optional<int> chosen = chosen_epoch(f);
    for (const json& r : f.log) {
      const int epoch = static_cast<int>(number_at(r, "epoch").value_or(0));
      const double step = number_at(r, "step").value_or(0);
      if (string_at(r, "kind") == "step") {
        const auto value = number_at(r, "loss");
        if (!value) continue;
        const double start = epoch_end.count(epoch - 1) ? epoch_end[epoch - 1] : 0.0;
        double x = epoch;
        if (epoch_end.count(epoch) && epoch_end[epoch] > start) x = epoch - 1 + (step - start) / (epoch_end[epoch] - start);
        train.points.push_back({x, *value});
      } else if (string_at(r, "kind") == "epoch") {
        if (const auto v = number_at(r, "val_loss")) {
          val_loss.points.push_back({static_cast<double>(epoch), *v});
          if (chosen && *chosen == epoch) val_loss.marks.push_back({static_cast<double>(epoch), *v});
        }
        if (const auto v = number_at(r, "val_maxf")) {
          val_maxf.points.push_back({static_cast<double>(epoch), *v * 100.0});
          if (chosen && *chosen == epoch) {
            val_maxf.marks.push_back({static_cast<double>(epoch), *v * 100.0});
            val_maxf.mark_title = "chosen epoch " + std::to_string(epoch) + ", validation MaxF " + pct(*v);
            val_maxf.label = fold + " (epoch " + std::to_string(epoch) + ")";
          }
        }
      }
    }
    if (!train.points.empty()) loss.push_back(train);
    if (!val_loss.points.empty()) loss.push_back(val_loss);
    if (!val_maxf.points.empty()) maxf.push_back(val_maxf);
  }
  if (loss.empty() && maxf.empty()) return "";
  std::ostringstream out;
  out << "<div class=\"charts\">";
  svg::LineChart chart;
  chart.x_label = "epoch";
  chart.width = 600;
  chart.integer_x = true;
  if (!loss.empty()) {
    chart.title = model.name + ": " + loss_label;
    chart.y_label = loss_label;
    out << svg::line_chart(loss, chart);
  }
  if (!maxf.empty()) {
    chart.title = model.name + ": validation MaxF";
    chart.y_label = "MaxF (%)";
    out << svg::line_chart(maxf, chart);
  }
  out << "</div>";
  return out.str();
}

Section learning_section(const ReportPage& page) {
  std::ostringstream out;
  out << "<p class=\"note\">Training loss per logged step (solid) and validation loss per epoch (dashed); "
         "validation MaxF per epoch. The circle marks the epoch each fold chose (its best validation "
         "MaxF), whose model was scored on the test set.</p>";
  bool any = false;
  for (std::size_t i = 0; i < page.models.size(); ++i) {
    const std::string charts = learning_curves(page.models[i]);
    if (charts.empty()) continue;
    any = true;
    if (page.models.size() > 1)
      out << "<details" << (i == 0 ? " open" : "") << "><summary>" << escape(page.models[i].name) << "</summary>"
          << charts << "</details>";
    else
      out << charts;
  }
  return {"learning", "Learning curves", any ? out.str() : ""};
}

// ---------------------------------------------------------------------------------------------
// PR curves

svg::Series curve_series(const json& curve, const std::string& label, std::size_t index) {
  svg::Series s;
  s.colour = svg::palette(index);
  const json& recall = at_or_null(curve, "recall");
  const json& precision = at_or_null(curve, "precision");
  if (recall.is_array() && precision.is_array())
    for (std::size_t k = 0; k < std::min(recall.size(), precision.size()); ++k)
      if (recall[k].is_number() && precision[k].is_number())
        s.points.push_back({recall[k].get<double>(), precision[k].get<double>()});
  const auto r = number_at(curve, "maxf_recall"), p = number_at(curve, "maxf_precision");
  if (r && p) s.marks.push_back({*r, *p});
  const auto maxf = number_at(curve, "maxf");
  s.label = label + (maxf ? "  MaxF " + pct(*maxf) : "");
  s.mark_title = maxf ? "MaxF " + pct(*maxf) : "";
  return s;
}

std::string pr_chart(const std::vector<svg::Series>& series, const std::string& title) {
  svg::LineChart chart;
  chart.title = title;
  chart.x_label = "recall";
  chart.y_label = "precision";
  chart.x = svg::Range{0, 1};
  chart.y = svg::Range{0, 1};
  // Two side by side in a 1280-pixel window.
  chart.width = 600;
  chart.height = 400;
  chart.legend_width = 190;
  // A zoom on the top right, where the curves of good models crowd, down to just below their
  // lowest MaxF point.
  double low = 1;
  for (const svg::Series& s : series)
    for (const svg::Point& m : s.marks) low = std::min({low, m.x, m.y});
  if (!series.empty() && low >= 0.55 && low < 1) {
    const double lo = std::max(0.5, std::floor((low - 0.03) * 20.0) / 20.0);
    chart.inset_x = svg::Range{lo, 1.0};
    chart.inset_y = svg::Range{lo, 1.0};
  }
  return svg::line_chart(series, chart);
}

Section pr_section(const ReportPage& page) {
  std::ostringstream out;
  bool any = false;
  for (const char* view : kViews) {
    std::vector<std::string> charts;
    if (page.kind == ReportKind::ablation || page.kind == ReportKind::compare) {
      // One curve per model: its first fold's.
      std::vector<svg::Series> series;
      for (const ModelRecord& m : page.models)
        for (const FoldRecord& f : m.folds) {
          const json& curve = at_or_null(at_or_null(f.pr_curves, view), RoadEvaluator::kAll);
          if (!curve.is_object()) continue;
          series.push_back(curve_series(curve, m.name + " f" + std::to_string(f.fold), series.size()));
          break;
        }
      if (!series.empty()) charts.push_back(pr_chart(series, "Test set, all, " + view_title(view) + ", per model"));
    } else {
      for (const ModelRecord& m : page.models) {
        std::vector<svg::Series> by_fold;
        const FoldRecord* first = nullptr;
        for (const FoldRecord& f : m.folds) {
          const json& curve = at_or_null(at_or_null(f.pr_curves, view), RoadEvaluator::kAll);
          if (!curve.is_object()) continue;
          if (!first) first = &f;
          by_fold.push_back(curve_series(curve, "fold " + std::to_string(f.fold), by_fold.size()));
        }
        if (by_fold.empty()) continue;
        charts.push_back(pr_chart(by_fold, m.name + ": test set, all, " + view_title(view) + ", per fold"));
        std::vector<svg::Series> by_category;
        const json& categories = at_or_null(first->pr_curves, view);
        std::vector<std::string> names;
        for (const auto& item : categories.items()) names.push_back(item.key());
        for (const std::string& c : ordered_categories(names))
          by_category.push_back(curve_series(categories.at(c), c, by_category.size()));
        charts.push_back(pr_chart(by_category, m.name + ": fold " + std::to_string(first->fold) + ", " +
                                                   view_title(view) + ", per category"));
      }
    }
    if (charts.empty()) continue;
    any = true;
    out << "<h3>" << view_title(view) << "</h3><div class=\"charts\">";
    for (const std::string& c : charts) out << c;
    out << "</div>";
  }
  if (!any) return {"pr", "PR curves", ""};
  return {"pr", "PR curves",
          "<p class=\"note\">Precision against recall over the thresholds k/255, from the first threshold "
          "where the model predicts any road; the circle is the MaxF point. The inset zooms into the top "
          "right.</p>" + out.str()};
}

// ---------------------------------------------------------------------------------------------
// Pictures

const char* const kColourKey =
    "<p class=\"key\">Overlay colours:<span style=\"background:#00ff00\"></span>road found (TP)"
    "<span style=\"background:#0000ff\"></span>false road (FP)"
    "<span style=\"background:#ff0000\"></span>road missed (FN); the rest is the camera image. "
    "Threshold: the fold's MaxF threshold on the test set.</p>";

const FoldRecord* first_fold_with(const ModelRecord& m, const std::string& kind) {
  for (const FoldRecord& f : m.folds)
    for (const HtmlPicture& p : f.pictures)
      if (p.kind == kind) return &f;
  return nullptr;
}

std::string figure(const HtmlPicture& p, const std::string& caption) {
  return "<figure><img alt=\"" + escape(p.frame) + "\" src=\"" + p.data_uri + "\"><figcaption>" +
         escape(caption) + "</figcaption></figure>";
}

std::string worst_frames(const ModelRecord& m, const FoldRecord* gallery, int k) {
  struct Sum {
    std::string category;
    double f1 = 0, precision = 0, recall = 0;
    int folds = 0;
  };
  std::map<std::string, Sum> by_frame;
  for (const FoldRecord& f : m.folds)
    for (const PerFrameRow& s : f.per_frame) {
      if (s.view != "perspective") continue;
      Sum& sum = by_frame[s.frame];
      sum.category = s.category;
      sum.f1 += s.f1;
      sum.precision += s.precision;
      sum.recall += s.recall;
      ++sum.folds;
    }
  if (by_frame.empty()) return "";
  std::vector<std::pair<std::string, Sum>> rows(by_frame.begin(), by_frame.end());
  for (auto& [frame, s] : rows) {
    s.f1 /= s.folds;
    s.precision /= s.folds;
    s.recall /= s.folds;
  }
  std::stable_sort(rows.begin(), rows.end(), [](const auto& a, const auto& b) { return a.second.f1 < b.second.f1; });
  if (static_cast<int>(rows.size()) > k) rows.resize(static_cast<std::size_t>(k));
  std::ostringstream out;
  out << "<h4>The " << rows.size() << " worst test frames by F1 (perspective, mean over folds)</h4>"
      << "<table class=\"sortable worst\"><thead><tr><th class=\"l\">frame</th><th class=\"l\">category</th>"
         "<th>F1</th><th>PRE</th><th>REC</th><th>folds</th><th class=\"l\">overlay</th></tr></thead><tbody>";
  for (const auto& [frame, s] : rows) {
    out << "<tr><td class=\"l\">" << escape(frame) << "</td><td class=\"l\">" << escape(s.category)
        << "</td><td data-v=\"" << number(s.f1, 6) << "\">" << pct(s.f1) << "</td><td data-v=\""
        << number(s.precision, 6) << "\">" << pct(s.precision) << "</td><td data-v=\"" << number(s.recall, 6)
        << "\">" << pct(s.recall) << "</td><td>" << s.folds << "</td><td class=\"l\">";
    if (gallery)
      for (const HtmlPicture& p : gallery->pictures)
        if (p.kind == "overlay" && p.frame == frame)
          out << "<img class=\"thumb\" alt=\"" << escape(frame) << "\" src=\"" << p.data_uri << "\">";
    out << "</td></tr>";
  }
  out << "</tbody></table>";
  return out.str();
}

std::string gallery(const ModelRecord& m, int k) {
  std::ostringstream out;
  const FoldRecord* fold = first_fold_with(m, "overlay");
  if (fold) {
    std::vector<std::string> categories;
    for (const HtmlPicture& p : fold->pictures)
      if (p.kind == "overlay") categories.push_back(p.category);
    std::sort(categories.begin(), categories.end());
    categories.erase(std::unique(categories.begin(), categories.end()), categories.end());
    for (const std::string& c : ordered_categories(categories)) {
      out << "<h4>" << escape(c) << " (fold " << fold->fold << ")</h4><div class=\"gallery\">";
      for (const HtmlPicture& p : fold->pictures)
        if (p.kind == "overlay" && p.category == c) out << figure(p, p.frame + ", fold " + std::to_string(fold->fold));
      out << "</div>";
    }
  }
  out << worst_frames(m, fold, k);
  return out.str();
}

Section gallery_section(const ReportPage& page) {
  std::ostringstream out;
  bool any = false;
  for (std::size_t i = 0; i < page.models.size(); ++i) {
    const std::string html = gallery(page.models[i], page.worst_frames);
    if (html.empty()) continue;
    if (page.models.size() > 1)
      out << "<details" << (!any ? " open" : "") << "><summary>" << escape(page.models[i].name) << "</summary>"
          << html << "</details>";
    else
      out << html;
    any = true;
  }
  if (!any) return {"overlays", "Overlays", ""};
  return {"overlays", "Overlays", kColourKey + out.str()};
}

Section gates_section(const ReportPage& page) {
  std::ostringstream out;
  bool any = false;
  for (const ModelRecord& m : page.models) {
    const FoldRecord* fold = first_fold_with(m, "gates");
    if (!fold) continue;
    any = true;
    out << "<h3>" << escape(m.name) << " (fold " << fold->fold << ")</h3><div class=\"gallery\">";
    for (const HtmlPicture& p : fold->pictures)
      if (p.kind == "gates") out << figure(p, p.frame);
    out << "</div>";
  }
  if (!any) return {"gates", "Attention gates", ""};
  return {"gates", "Attention gates",
          "<p class=\"note\">The spatial gate of each stream (which sensor the model trusts where): blue 0, "
          "red 1, over the grey camera image.</p>" + out.str()};
}

// ---------------------------------------------------------------------------------------------
// Provenance

void flatten(const json& j, const std::string& prefix, std::vector<std::pair<std::string, std::string>>& out) {
  if (j.is_object() && !j.empty()) {
    for (const auto& item : j.items()) flatten(item.value(), prefix.empty() ? item.key() : prefix + "." + item.key(), out);
    return;
  }
  out.emplace_back(prefix, j.is_string() ? j.get<std::string>() : j.dump());
}

Section provenance_section(const json& report) {
  const json& provenance = at_or_null(report, "provenance");
  if (!provenance.is_object() || provenance.empty()) return {"provenance", "Provenance", ""};
  std::vector<std::pair<std::string, std::string>> rows;
  flatten(provenance, "", rows);
  std::ostringstream out;
  out << "<dl class=\"prov\">";
  for (const auto& [key, value] : rows) out << "<dt>" << escape(key) << "</dt><dd>" << escape(value) << "</dd>";
  out << "</dl>";
  return {"provenance", "Provenance", out.str()};
}

// ---------------------------------------------------------------------------------------------
// Robustness

Section robustness_clean_section(const json& report) {
  const json& models = at_or_null(report, "models");
  std::ostringstream out;
  out << "<table class=\"sortable\"><thead><tr><th class=\"l\">Model</th><th class=\"l\">Topology</th>"
         "<th class=\"l\">Inputs</th><th>frames</th>";
  std::vector<std::string> views = {"perspective"};
  for (const json& m : models)
    if (at_or_null(at_or_null(m, "clean"), "bev").is_object()) {
      views.push_back("bev");
      break;
    }
  for (const std::string& v : views) {
    const char* short_view = v == "bev" ? "BEV" : "persp.";
    out << "<th>" << short_view << " clean</th><th>" << short_view << " corrupted</th><th>" << short_view
        << " relative</th>";
  }
  out << "</tr></thead><tbody>";
  for (const json& m : models) {
    out << "<tr><td class=\"l\">" << escape(model_name(m)) << degenerate_badge(m) << "</td><td class=\"l\">"
        << escape(string_at(m, "topology")) << "</td><td class=\"l\">" << escape(string_at(m, "inputs"))
        << "</td><td>" << number(number_at(m, "frames").value_or(0), 0) << "</td>";
    for (const std::string& v : views) {
      auto cell = [&](std::optional<double> x) {
        out << "<td data-v=\"" << (x ? number(*x, 6) : "") << "\">" << (x ? pct(*x) : "n/a") << "</td>";
      };
      cell(number_at(at_or_null(at_or_null(m, "clean"), v), "maxf"));
      cell(number_at(at_or_null(m, "mean_maxf"), v));
      cell(number_at(at_or_null(m, "mean_relative"), v));
    }
    out << "</tr>";
  }
  out << "</tbody></table><p class=\"note\">MaxF in percent: clean, and the mean over the corruptions that "
         "apply to the model (each the mean over its severities); relative: corrupted over clean.</p>";
  return {"clean", "Clean and corrupted", out.str()};
}

// A cell's colour position in [-1, 1]: the square root of its distance from clean over the
// largest distance, so that a drop of a few points shows beside a missing sensor's.
double heat(double difference, double scale) {
  const double t = std::sqrt(std::min(1.0, std::abs(difference) / scale));
  return difference < 0 ? -t : t;
}

Section robustness_heat_section(const json& report) {
  const json& models = at_or_null(report, "models");
  const json& corruptions = at_or_null(report, "corruptions");
  std::vector<std::string> severities;
  if (at_or_null(report, "severities").is_array())
    for (const json& s : report.at("severities")) severities.push_back(s.dump());
  std::vector<std::string> names;
  if (corruptions.is_array())
    for (const json& c : corruptions) names.push_back(string_at(c, "name"));
  std::ostringstream out;
  for (const char* view : kViews) {
    // The colour scale: the largest distance from the clean score over every cell.
    double scale = 0.01;
    bool any = false;
    for (const json& m : models) {
      const auto clean = number_at(at_or_null(at_or_null(m, "clean"), view), "maxf");
      if (!clean) continue;
      for (const std::string& name : names)
        for (const std::string& s : severities)
          if (const auto v = number_at(at_or_null(at_or_null(at_or_null(at_or_null(at_or_null(m, "corruptions"), name),
                                                                        "severities"), s), view), "maxf")) {
            scale = std::max(scale, std::abs(*v - *clean));
            any = true;
          }
    }
    if (!any) continue;
    out << "<h3>" << view_title(view) << "</h3><table class=\"heatmap\"><thead><tr><th class=\"l\" rowspan=\"2\">"
           "Model</th><th rowspan=\"2\">clean</th>";
    for (const std::string& name : names)
      out << "<th colspan=\"" << severities.size() + 1 << "\">" << escape(name) << "</th>";
    out << "</tr><tr>";
    for (std::size_t n = 0; n < names.size(); ++n) {
      for (const std::string& s : severities) out << "<th>" << escape(s) << "</th>";
      out << "<th>mean</th>";
    }
    out << "</tr></thead><tbody>";
    for (const json& m : models) {
      const auto clean = number_at(at_or_null(at_or_null(m, "clean"), view), "maxf");
      out << "<tr><td class=\"l\">" << escape(model_name(m)) << "</td><td class=\"heat\">"
          << (clean ? pct(*clean) : "n/a") << "</td>";
      for (const std::string& name : names) {
        const json& c = at_or_null(at_or_null(m, "corruptions"), name);
        const bool applies = c.value("applies", true);
        auto cell = [&](std::optional<double> v, const std::string& what) {
          if (!applies || !v || !clean) {
            out << "<td class=\"na\" title=\"" << escape(what) << ": does not apply\">n/a</td>";
            return;
          }
          const std::string bg = svg::diverging(heat(*v - *clean, scale));
          out << "<td class=\"heat\" style=\"background:" << bg << ";color:" << svg::readable_on(bg) << "\" title=\""
              << escape(model_name(m) + ", " + what + ": " + pct(*v) + " (" + (*v >= *clean ? "+" : "") +
                        pct(*v - *clean) + " pp from clean)")
              << "\">" << pct(*v) << "</td>";
        };
        for (const std::string& s : severities)
          cell(number_at(at_or_null(at_or_null(at_or_null(c, "severities"), s), view), "maxf"),
               name + " severity " + s);
        cell(number_at(at_or_null(c, "mean_maxf"), view), name + " mean");
      }
      out << "</tr>";
    }
    out << "</tbody></table>";
    out << "<p class=\"key\">Colour: MaxF minus the model's clean MaxF"
        << "<span style=\"background:" << svg::diverging(-1) << "\"></span>−" << pct(scale, 1) << " pp"
        << "<span style=\"background:" << svg::diverging(-0.5) << "\"></span>−" << pct(scale / 4, 1) << " pp"
        << "<span style=\"background:" << svg::diverging(0) << "\"></span>clean"
        << "<span style=\"background:" << svg::diverging(0.5) << "\"></span>+" << pct(scale / 4, 1) << " pp"
        << "<span style=\"background:" << svg::diverging(1) << "\"></span>+" << pct(scale, 1)
        << " pp (a square-root scale, so that small changes show); the number in each cell is the "
           "absolute MaxF (%).</p>";
  }
  return {"heatmap", "Corruptions × severities", out.str()};
}

// ---------------------------------------------------------------------------------------------
// Ensemble

Section ensemble_section(const json& report) {
  std::vector<std::pair<std::string, const json*>> rows;
  const std::string method = string_at(report, "method");
  if (at_or_null(at_or_null(report, "ensemble"), "scores").is_object())
    rows.push_back({"ensemble (" + method + ")", &report.at("ensemble").at("scores")});
  if (at_or_null(report, "members").is_array())
    for (const json& m : report.at("members"))
      if (at_or_null(m, "scores").is_object()) rows.push_back({model_name(m), &m.at("scores")});
  if (at_or_null(report, "mean_of_members").is_object()) rows.push_back({"mean of members", &report.at("mean_of_members")});
  std::ostringstream out;
  out << "<p class=\"note\">" << escape(std::to_string(rows.size() > 2 ? rows.size() - 2 : 0))
      << " members merged by " << escape(method) << " on the " << escape(string_at(report, "split"))
      << " split; scores in percent. Click a column header to sort.</p>";
  for (const char* view : kViews) {
    std::vector<std::string> categories;
    for (const auto& r : rows)
      if (at_or_null(*r.second, view).is_object())
        for (const auto& item : r.second->at(view).items()) categories.push_back(item.key());
    std::sort(categories.begin(), categories.end());
    categories.erase(std::unique(categories.begin(), categories.end()), categories.end());
    for (const std::string& c : ordered_categories(categories)) {
      out << "<h3>" << escape(c) << ", " << view_title(view) << "</h3><table class=\"sortable\"><thead><tr>"
          << "<th class=\"l\">Model</th>";
      for (const MetricColumn& m : kMetrics) out << "<th>" << m.label << "</th>";
      out << "</tr></thead><tbody>";
      for (const auto& [label, scores] : rows) {
        const json& metrics = at_or_null(at_or_null(*scores, view), c);
        if (!metrics.is_object()) continue;
        out << "<tr" << (label.rfind("ensemble", 0) == 0 ? " class=\"best\"" : "") << "><td class=\"l\">"
            << escape(label) << "</td>";
        for (const MetricColumn& m : kMetrics) {
          const auto v = number_at(metrics, m.key);
          out << "<td data-v=\"" << (v ? number(*v, 6) : "") << "\">" << (v ? pct(*v) : "–") << "</td>";
        }
        out << "</tr>";
      }
      out << "</tbody></table>";
    }
  }
  return {"ensemble", "Ensemble and members", out.str()};
}

std::string page_title(const ReportPage& page) {
  switch (page.kind) {
    case ReportKind::cv:
    case ReportKind::ablation: {
      const std::string t = string_at(page.report, "title");
      return t.empty() ? (page.kind == ReportKind::cv ? "Cross-validation report" : "Ablation") : t;
    }
    case ReportKind::robustness: {
      const json& m = at_or_null(page.report, "models");
      const json& c = at_or_null(page.report, "corruptions");
      const std::size_t models = m.is_array() ? m.size() : 0, corruptions = c.is_array() ? c.size() : 0;
      return "Robustness: " + std::to_string(models) + (models == 1 ? " model" : " models") + " x " +
             std::to_string(corruptions) + (corruptions == 1 ? " corruption" : " corruptions");
    }
    case ReportKind::ensemble:
      return "Ensemble (" + string_at(page.report, "method") + ")";
    case ReportKind::compare: {
      const std::string t = string_at(page.report, "title");
      return t.empty() ? "Comparison of runs" : t;
    }
  }
  return "roadfuse report";
}

}  // namespace

const char* report_json_name(ReportKind kind) {
  switch (kind) {
    case ReportKind::cv: return "report.json";
    case ReportKind::ablation: return "ablation.json";
    case ReportKind::robustness: return "robustness.json";
    case ReportKind::ensemble: return "ensemble.json";
    case ReportKind::compare: return "compare.json";
  }
  return "report.json";
}

std::string picture_data_uri(const std::string& path, int max_width) {
  const std::string bytes = nn::read_file(path);
  const std::vector<uint8_t> buffer(bytes.begin(), bytes.end());
  cv::Mat image = cv::imdecode(buffer, cv::IMREAD_COLOR);
  if (image.empty()) throw std::runtime_error(path + ": not an image OpenCV can read");
  if (image.cols > max_width) {
    cv::Mat small;
    const double scale = static_cast<double>(max_width) / image.cols;
    cv::resize(image, small, cv::Size(), scale, scale, cv::INTER_AREA);
    image = small;
  }
  std::vector<uint8_t> encoded;
  if (!cv::imencode(".jpg", image, encoded, {cv::IMWRITE_JPEG_QUALITY, 88}))
    throw std::runtime_error(path + ": cannot encode the picture as JPEG");
  return "data:image/jpeg;base64," +
         base64(std::string_view(reinterpret_cast<const char*>(encoded.data()), encoded.size()));
}

ReportPage read_report_page(const std::string& dir, ReportKind kind) {
  ReportPage page;
  page.kind = kind;
  page.folder = dir;
  const fs::path root(dir);
  const fs::path json_path = root / report_json_name(kind);
  if (!fs::exists(json_path)) throw std::runtime_error(json_path.string() + ": no such file (the run's report)");
  page.report = read_json_file(json_path.string());
  if (kind == ReportKind::cv || kind == ReportKind::ablation || kind == ReportKind::compare) {
    // A compared run's folds are in its own folder ("runs": [{name, folder}]): fold_K/, or, for a
    // train run, the folder itself.
    std::map<std::string, fs::path> run_folders;
    if (kind == ReportKind::compare)
      if (const json& runs = at_or_null(page.report, "runs"); runs.is_array())
        for (const json& r : runs) run_folders[string_at(r, "name")] = fs::path(string_at(r, "folder"));
    const json& models = at_or_null(page.report, "models");
    if (!models.is_array()) throw std::runtime_error(json_path.string() + ": field 'models': expected an array");
    for (const json& m : models) {
      ModelRecord record;
      record.name = model_name(m);
      const fs::path model_dir = kind == ReportKind::ablation ? root / record.name
                                 : kind == ReportKind::compare ? run_folders[record.name]
                                                               : root;
      const bool train_run = kind == ReportKind::compare && !model_dir.empty() && fs::exists(model_dir / "metrics.json");
      const json& folds = at_or_null(m, "folds");
      if (folds.is_array() && !(kind == ReportKind::compare && model_dir.empty()))
        for (const json& f : folds) {
          const int fold = static_cast<int>(number_at(f, "fold").value_or(0));
          record.folds.push_back(read_fold(train_run ? model_dir : model_dir / ("fold_" + std::to_string(fold)), fold));
        }
      page.models.push_back(std::move(record));
    }
  }
  if (kind == ReportKind::robustness && fs::exists(root / "contact_sheet.png"))
    page.run_pictures.push_back(picture_data_uri((root / "contact_sheet.png").string(), 1200));
  return page;
}

std::string render_report_html(const ReportPage& page) {
  std::vector<Section> sections;
  switch (page.kind) {
    case ReportKind::cv:
    case ReportKind::ablation:
    case ReportKind::compare:
      sections.push_back(summary_section(page));
      if (page.kind == ReportKind::ablation) sections.push_back(ablation_section(page));
      if (page.kind == ReportKind::compare) sections.push_back(compare_section(page));
      sections.push_back(fold_spread_section(page));
      sections.push_back(learning_section(page));
      sections.push_back(pr_section(page));
      sections.push_back(gallery_section(page));
      sections.push_back(gates_section(page));
      break;
    case ReportKind::robustness:
      sections.push_back(robustness_clean_section(page.report));
      sections.push_back(robustness_heat_section(page.report));
      if (!page.run_pictures.empty()) {
        std::string html = "<p class=\"note\">What each corruption does to one test frame: the camera "
                           "image above its ADI, clean and at each severity.</p>";
        for (const std::string& uri : page.run_pictures)
          html += "<figure style=\"max-width:1220px\"><img alt=\"contact sheet\" src=\"" + uri + "\"></figure>";
        sections.push_back({"contact", "Contact sheet", html});
      }
      break;
    case ReportKind::ensemble:
      sections.push_back(ensemble_section(page.report));
      break;
  }
  sections.push_back(provenance_section(page.report));
  std::erase_if(sections, [](const Section& s) { return s.html.empty(); });

  const std::string title = page_title(page);
  const char* kind_name = page.kind == ReportKind::cv          ? "cross-validation"
                          : page.kind == ReportKind::ablation  ? "ablation"
                          : page.kind == ReportKind::robustness ? "robustness benchmark"
                          : page.kind == ReportKind::compare    ? "comparison"
                                                                : "ensemble";
  std::ostringstream out;
  out << "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
         "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
         "<title>" << escape(title) << "</title><style>" << kStyle << "</style></head><body>\n"
      << kScriptTop << "<header><h1>" << escape(title) << "</h1><p>roadfuse " << kind_name << " report of "
      << escape(page.folder) << "</p></header>\n<nav>";
  for (const Section& s : sections) out << "<a href=\"#" << s.id << "\">" << escape(s.title) << "</a>";
  out << "</nav>\n<main>\n";
  for (const Section& s : sections)
    out << "<section id=\"" << s.id << "\"><h2>" << escape(s.title) << "</h2>\n" << s.html << "\n</section>\n";
  out << "</main>\n<pre id=\"page-check\" hidden data-errors=\"-1\" data-resources=\"-1\"></pre>\n"
      << kScriptBottom << "</body></html>\n";
  return out.str();
}

void write_report_html(const std::string& dir, ReportKind kind) {
  nn::write_file_atomic((fs::path(dir) / "report.html").string(), render_report_html(read_report_page(dir, kind)));
}

}  // namespace roadfuse::eval
