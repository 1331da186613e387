// report.html (eval/report_html.h) on in-memory and on-disk runs, and its SVG helpers.
#include <catch2/catch.hpp>

#include <opencv2/imgcodecs.hpp>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <regex>

#include "eval/pictures.h"
#include "eval/report.h"
#include "eval/report_html.h"
#include "eval/svg.h"
#include "nn/atomic_file.h"

using namespace roadfuse;
using namespace roadfuse::eval;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

RoadMetrics scores(double maxf) {
  RoadMetrics m;
  m.precision = maxf - 0.01;
  m.recall = maxf + 0.005;
  m.maxf = maxf;
  m.ap = maxf - 0.02;
  m.iou = maxf - 0.1;
  m.threshold_byte = 128;
  m.threshold = 128 / 255.0;
  m.positives = 100;
  m.negatives = 300;
  // Counts of a model that is not degenerate (eval/degenerate.h): some road predicted, some not.
  m.tp = 90;
  m.fp = 10;
  m.fn = 10;
  m.tn = 290;
  m.frames = 4;
  return m;
}

ModelResult model(const std::string& name, const std::string& topology, const std::string& inputs,
                  std::vector<double> maxf) {
  ModelResult m;
  m.name = name;
  m.topology = topology;
  m.inputs = inputs;
  for (std::size_t k = 0; k < maxf.size(); ++k) {
    FoldResult f;
    f.fold = static_cast<int>(k);
    f.perspective = {{"um", scores(maxf[k] - 0.01)}, {"uu", scores(maxf[k] + 0.01)}, {"all", scores(maxf[k])}};
    f.bev = {{"all", scores(maxf[k] - 0.02)}};
    m.folds.push_back(f);
  }
  return m;
}

// The references of a page that point outside it: src= or href= not to a data: URI or an anchor,
// url(...) not of data:, <link>, @import.
std::vector<std::string> external_references(const std::string& html) {
  std::vector<std::string> found;
  const std::regex attribute(R"((src|href)\s*=\s*(?!["']?(data:|#))["']?[^"'\s>]*)", std::regex::icase);
  for (auto it = std::sregex_iterator(html.begin(), html.end(), attribute); it != std::sregex_iterator(); ++it)
    found.push_back(it->str());
  const std::regex other(R"(url\((?!\s*["']?data:)|<link\b|@import|<iframe\b|<object\b)", std::regex::icase);
  for (auto it = std::sregex_iterator(html.begin(), html.end(), other); it != std::sregex_iterator(); ++it)
    found.push_back(it->str());
  return found;
}

std::size_t count(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

// A fold's training log: `epochs` epochs of 4 steps, validation MaxF peaking at `best` (1-based).
std::vector<json> training_log(int epochs, int best) {
  std::vector<json> log;
  int step = 0;
  for (int e = 1; e <= epochs; ++e) {
    for (int s = 0; s < 4; ++s)
      log.push_back({{"kind", "step"}, {"epoch", e}, {"step", ++step}, {"loss", 1.0 / (step + 1)}, {"lr", 1e-3}});
    log.push_back({{"kind", "epoch"}, {"epoch", e}, {"step", step}, {"val_loss", 0.5 / e},
                   {"val_maxf", e == best ? 0.93 : 0.90 + 0.001 * e}});
  }
  return log;
}

json curves() {
  json c = {{"recall", {0.1, 0.5, 0.9, 0.97, 1.0}},
            {"precision", {0.99, 0.98, 0.96, 0.93, 0.4}},
            {"maxf", 0.95},
            {"maxf_recall", 0.97},
            {"maxf_precision", 0.93}};
  return {{"perspective", {{"um", c}, {"all", c}}}, {"bev", {{"all", c}}}};
}

ReportPage cv_page() {
  ModelResult m = model("early <rgb+adi>", "early", "rgb+adi", {0.95, 0.96, 0.97});
  ReportOptions options;
  options.title = "Cross-validation: early_rgb_adi (3 folds)";
  ReportPage page;
  page.kind = ReportKind::cv;
  page.folder = "runs/demo_cv";
  page.report = report_json({m}, options);
  page.report["provenance"] = {{"version", "0.1.0"}, {"git_commit", "abc123"}, {"cpu", {{"model", "Zen 4"}}}};
  ModelRecord record;
  record.name = m.name;
  for (int k = 0; k < 3; ++k) {
    FoldRecord f;
    f.fold = k;
    f.metrics = {{"best_epoch", 2}, {"config", {{"train", {{"loss", "bce_dice"}, {"pos_weight", 2.0}}}}}};
    f.log = training_log(4, 3);
    f.pr_curves = curves();
    f.pictures.push_back({"uu_000001", "uu", "overlay", "data:image/jpeg;base64,AAAA"});
    f.pictures.push_back({"um_000002", "um", "overlay", "data:image/jpeg;base64,BBBB"});
    f.per_frame = {{"um_000002", "um", "perspective", 0.80, 0.9, 0.72},
                   {"uu_000001", "uu", "perspective", 0.60, 0.5, 0.75},
                   {"uu_000001", "uu", "bev", 0.10, 0.1, 0.1}};
    record.folds.push_back(f);
  }
  page.models.push_back(record);
  return page;
}

}  // namespace

TEST_CASE("eval: svg helpers escape, tick and colour", "[eval][html]") {
  CHECK(svg::escape("a<b & \"c\"") == "a&lt;b &amp; &quot;c&quot;");
  CHECK(svg::number(-0.0001, 2) == "0.00");
  CHECK(svg::number(1.005, 1) == "1.0");
  const std::vector<double> t = svg::ticks(0.0, 1.0, 5);
  REQUIRE(t.size() == 6);
  CHECK(t.front() == 0.0);
  CHECK(t.back() == Approx(1.0));
  CHECK(svg::ticks(93.2, 97.9).front() == Approx(94.0));
  CHECK(svg::diverging(0) == "#ffffff");
  CHECK(svg::diverging(-1) == "#c0392b");
  CHECK(svg::diverging(1) == "#2166ac");
  CHECK(svg::diverging(-7) == svg::diverging(-1));
  CHECK(svg::readable_on("#1b7837") == "#fff");
  CHECK(svg::readable_on("#f7fcf5") == "#000");
  svg::LineChart chart;
  chart.title = "t<1>";
  chart.inset_x = svg::Range{0.8, 1.0};
  chart.inset_y = svg::Range{0.8, 1.0};
  const std::string s = svg::line_chart({{"a", "", {{0, 0}, {1, 1}}, false, {{0.5, 0.5}}, "m"}}, chart);
  CHECK(s.rfind("<svg", 0) == 0);
  CHECK(count(s, "<polyline") == 2);  // the plot and its zoom
  CHECK(count(s, "<circle") == 2);
  CHECK(s.find("t&lt;1&gt;") != std::string::npos);
  CHECK(external_references(s).empty());
  // The check itself finds what it looks for.
  CHECK(external_references("<img src=\"http://host/a.png\"><a href='b.html'>").size() == 2);
  CHECK(external_references("<style>p{background:url(x.png)}</style><link rel=x>").size() == 2);
  CHECK(external_references("<img src=\"data:image/png;base64,AA\"><a href=\"#top\">").empty());
}

TEST_CASE("eval: report.html of a cv run: the table, curves, gallery, provenance, no external reference",
          "[eval][html]") {
  ReportPage page = cv_page();
  page.report["models"][0]["degenerate"] = {{"flag", true}, {"reason", "recall 100 % at the road share"}};
  const std::string html = render_report_html(page);
  CHECK(html.rfind("<!DOCTYPE html>", 0) == 0);
  CHECK(html.find("</html>") != std::string::npos);
  CHECK(external_references(html).empty());
  // The summary of one model: a sortable table per view, a row per category (main first).
  CHECK(count(html, "<table class=\"sortable summary\"") == 2);
  CHECK(html.find("data-view=\"bev\"") != std::string::npos);
  CHECK(html.find("<td class=\"l\">all</td>") < html.find("<td class=\"l\">um</td>"));
  CHECK(html.find("<td class=\"l\">um</td>") < html.find("<td class=\"l\">uu</td>"));
  // The model name is escaped; its MaxF mean ± std in percent (0.96 ± 0.01).
  CHECK(html.find("early &lt;rgb+adi&gt;") != std::string::npos);
  CHECK(html.find("early <rgb+adi>") == std::string::npos);
  CHECK(html.find("96.00 <span class=\"pm\">± 1.00</span>") != std::string::npos);
  // Flagged degenerate, with the reason; one model has no "best".
  CHECK(html.find("class=\"badge\" title=\"recall 100 % at the road share\">degenerate") != std::string::npos);
  CHECK(html.find("class=\"best\"") == std::string::npos);
  // Learning curves name the loss and mark the chosen epoch (best_epoch 2 -> epoch 3).
  CHECK(html.find("early &lt;rgb+adi&gt;: BCE + Dice loss, pos_weight 2") != std::string::npos);
  CHECK(html.find("chosen epoch 3, validation MaxF 93.00") != std::string::npos);
  // PR curves in both views, with the zoom.
  CHECK(html.find("perspective view, per fold") != std::string::npos);
  CHECK(html.find("bird&#39;s-eye view, per fold") != std::string::npos);
  CHECK(html.find(">zoom</text>") != std::string::npos);
  CHECK(count(html, "<svg class=\"chart\"") >= 6);
  // The gallery per category in KITTI order with the colour key, and the worst frames by F1
  // (perspective only: uu_000001 at 60.00 first).
  CHECK(html.find("road missed (FN)") != std::string::npos);
  CHECK(html.find("<h4>um (fold 0)</h4>") < html.find("<h4>uu (fold 0)</h4>"));
  CHECK(html.find("src=\"data:image/jpeg;base64,AAAA\"") != std::string::npos);
  const std::size_t worst = html.find("worst test frames by F1");
  REQUIRE(worst != std::string::npos);
  CHECK(html.find("uu_000001", worst) < html.find("um_000002", worst));
  CHECK(html.find("60.00", worst) != std::string::npos);
  CHECK(html.find("10.00", worst) == std::string::npos);
  // Provenance, nested keys dotted.
  CHECK(html.find("<dt>git_commit</dt><dd>abc123</dd>") != std::string::npos);
  CHECK(html.find("<dt>cpu.model</dt><dd>Zen 4</dd>") != std::string::npos);
  // The self-check the browser test reads, and the sorting script.
  CHECK(html.find("id=\"page-check\"") != std::string::npos);
  CHECK(html.find("table.sortable") != std::string::npos);
  // The same input gives the same page.
  CHECK(render_report_html(page) == html);

  // Without the optional parts the sections are left out, not empty.
  ReportPage bare = cv_page();
  bare.models.clear();
  bare.report.erase("provenance");
  const std::string plain = render_report_html(bare);
  CHECK(plain.find("id=\"learning\"") == std::string::npos);
  CHECK(plain.find("id=\"provenance\"") == std::string::npos);
  CHECK(plain.find("id=\"overlays\"") == std::string::npos);
  CHECK(plain.find("class=\"badge\"") == std::string::npos);
  CHECK(external_references(plain).empty());
}

TEST_CASE("eval: report.html of an ablation: topology x inputs with significance marks", "[eval][html]") {
  // Against early_rgb_adi, early_rgb is lower on every fold by 2.5-3 points (an interval above
  // 0), cross_rgb_adi by -0.5..1.5 (an interval across 0).
  std::vector<ModelResult> models = {model("early_rgb_adi", "early", "rgb+adi", {0.96, 0.97, 0.98}),
                                     model("early_rgb", "early", "rgb", {0.93, 0.945, 0.95}),
                                     model("cross_rgb_adi", "cross", "rgb+adi", {0.955, 0.975, 0.965}),
                                     model("cross_rgb", "cross", "rgb", {0.99, 0.99, 0.99})};
  ReportOptions options;
  options.ablation = true;
  ReportPage page;
  page.kind = ReportKind::ablation;
  page.report = report_json(models, options);  // with its "comparisons" (eval/comparison.h)
  // cross_rgb collapsed: its higher MaxF must not make it the best.
  page.report["models"][3]["degenerate"] = {{"flag", true}, {"reason", "constant predictions"}};
  for (const ModelResult& m : models) page.models.push_back({m.name, {}});
  const std::string html = render_report_html(page);
  CHECK(external_references(html).empty());
  // Rows labelled Topology | Inputs; a table per view x category (perspective: all, um, uu; bev:
  // all). Bold is the best non-degenerate mean: early_rgb_adi's MaxF 97.00, not cross_rgb's 99.00,
  // whose row is flagged.
  CHECK(html.find("<th class=\"l\">Topology</th><th class=\"l\">Inputs</th>") != std::string::npos);
  CHECK(count(html, "<table class=\"sortable summary\"") == 4);
  CHECK(html.find("data-view=\"bev\" data-category=\"all\"") != std::string::npos);
  CHECK(html.find("<td data-v=\"0.970000\" class=\"best\">97.00 <span class=\"pm\">± 1.00</span>") != std::string::npos);
  CHECK(html.find("class=\"best\">99.00") == std::string::npos);
  CHECK(html.find("<tr class=\"degenerate\"><td class=\"l\" title=\"cross_rgb\">") != std::string::npos);
  CHECK(html.find("cross / rgb is degenerate: constant predictions") != std::string::npos);
  // The matrix: the best (non-degenerate) cell bold; early_rgb marked below it, cross_rgb_adi not
  // distinguishable, the degenerate cross_rgb flagged.
  auto matrix_of = [](const std::string& page_html) {
    const std::size_t at = page_html.find("<table class=\"matrix\">");
    REQUIRE(at != std::string::npos);
    return page_html.substr(at, page_html.find("</table>", at) - at);
  };
  const std::string table = matrix_of(html);
  CHECK(table.find("<th class=\"l\">early</th>") != std::string::npos);
  CHECK(table.find("<th>rgb+adi</th><th>rgb</th>") != std::string::npos);
  const std::size_t best = table.find("heat best");
  REQUIRE(best != std::string::npos);
  CHECK(table.find("title=\"early_rgb_adi\"", best) < table.find("</td>", best));
  CHECK(count(table, "heat best") == 1);
  CHECK(table.find("title=\"early_rgb\">94.17") != std::string::npos);
  CHECK(count(table, "▼") == 1);
  CHECK(table.find("title=\"early_rgb\">94.17 <span class=\"pm\">± 1.04</span> <span class=\"sig\"") != std::string::npos);
  CHECK(count(table, "≈") >= 1);
  CHECK(table.find("degenerate") != std::string::npos);
  // The comparisons as a sortable table in percent points: early_rgb_adi - early_rgb = 2.83.
  const std::size_t comparisons = html.find("table class=\"sortable comparisons\"");
  REQUIRE(comparisons != std::string::npos);
  const std::size_t row = html.find("<td class=\"l\">early_rgb_adi</td><td class=\"l\">early_rgb</td>", comparisons);
  REQUIRE(row != std::string::npos);
  CHECK(html.find(">2.83</td>", row) < html.find("</tr>", row));
  CHECK(html.find("<span class=\"sig\">yes</span>", row) < html.find("</tr>", row));

  // A flat layout of the same fields is read too.
  page.report["comparisons"] = json::array(
      {{{"a", "early_rgb_adi"}, {"b", "early_rgb"}, {"mean_diff", 0.03}, {"ci_low", 0.02}, {"ci_high", 0.04},
        {"p_t", 0.0004}, {"p_wilcoxon", 0.25}, {"significant", true}},
       {{"a", "early_rgb_adi"}, {"b", "cross_rgb_adi"}, {"mean_diff", 0.005}, {"ci_low", -0.01}, {"ci_high", 0.02},
        {"p_t", 0.31}, {"p_wilcoxon", 0.5}, {"significant", false}}});
  const std::string flat = render_report_html(page);
  CHECK(count(matrix_of(flat), "▼") == 1);
  CHECK(count(matrix_of(flat), "≈") == 1);
  const std::size_t flat_table = flat.find("table class=\"sortable comparisons\"");
  REQUIRE(flat_table != std::string::npos);
  CHECK(flat.find("[2.00, 4.00]", flat_table) != std::string::npos);
  CHECK(flat.find("4.0e-04", flat_table) != std::string::npos);
}

TEST_CASE("eval: report.html of a robustness run: a diverging heat map around the clean score", "[eval][html]") {
  json cell_low = {{"perspective", {{"maxf", 0.80}}}};
  json cell_high = {{"perspective", {{"maxf", 0.95}}}};
  json report = {
      {"severities", {1, 2}},
      {"corruptions", {{{"name", "fog"}}, {{"name", "lidar_dropout"}}}},
      {"models",
       {{{"name", "rgb"}, {"topology", "single"}, {"inputs", "rgb"}, {"frames", 6},
         {"clean", {{"perspective", {{"maxf", 0.90}}}}},
         {"mean_maxf", {{"perspective", 0.875}}},
         {"mean_relative", {{"perspective", 0.97}}},
         {"corruptions",
          {{"fog", {{"applies", true}, {"severities", {{"1", cell_high}, {"2", cell_low}}},
                    {"mean_maxf", {{"perspective", 0.875}}}}},
           {"lidar_dropout", {{"applies", false}, {"severities", json::object()}}}}}}}}};
  ReportPage page;
  page.kind = ReportKind::robustness;
  page.report = report;
  const std::string html = render_report_html(page);
  CHECK(external_references(html).empty());
  CHECK(html.find("Robustness: 1 model x 2 corruptions") != std::string::npos);
  // The absolute MaxF in each cell, coloured by its distance from clean (90.00): 80.00 is the
  // farthest below (full red), 95.00 above (half as far: sqrt(0.5) of full blue), a corruption
  // that does not apply n/a.
  CHECK(html.find("background:" + svg::diverging(-1) + ";color:#fff\" title=\"rgb, fog severity 2: 80.00 (-10.00 pp from clean)\">80.00") !=
        std::string::npos);
  CHECK(html.find("background:" + svg::diverging(std::sqrt(0.5)) + ";") != std::string::npos);
  CHECK(html.find(">95.00</td>") != std::string::npos);
  CHECK(html.find("lidar_dropout severity 1: does not apply") != std::string::npos);
  CHECK(html.find("<th colspan=\"3\">fog</th>") != std::string::npos);
}

TEST_CASE("eval: report.html of an ensemble lists the ensemble, members and their mean", "[eval][html]") {
  const json m = {{"perspective", {{"all", metrics_to_json(scores(0.95))}}}};
  const json e = {{"perspective", {{"all", metrics_to_json(scores(0.97))}}}};
  ReportPage page;
  page.kind = ReportKind::ensemble;
  page.report = {{"method", "mean"}, {"split", "test"},
                 {"members", {{{"name", "a"}, {"scores", m}}, {{"name", "b"}, {"scores", m}}}},
                 {"ensemble", {{"scores", e}}},
                 {"mean_of_members", {{"perspective", {{"all", {{"maxf", 0.95}}}}}}}};
  const std::string html = render_report_html(page);
  CHECK(external_references(html).empty());
  CHECK(html.find("ensemble (mean)</td><td data-v=\"0.960000\">96.00</td>") != std::string::npos);
  CHECK(html.find("<td class=\"l\">mean of members</td>") != std::string::npos);
  CHECK(html.find("2 members merged by mean on the test split") != std::string::npos);
}

TEST_CASE("eval: report.html from a run folder: fold files, pictures as data URIs, clear errors",
          "[eval][html]") {
  const fs::path dir = fs::temp_directory_path() / ("roadfuse_test_report_html_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "fold_0" / "pictures");
  CHECK_THROWS_WITH(write_report_html(dir.string(), ReportKind::cv), Catch::Contains("report.json: no such file"));

  ModelResult m = model("early_rgb_adi", "early", "rgb+adi", {0.95});
  write_report(dir.string(), {m});
  nn::write_file_atomic((dir / "fold_0" / "metrics.json").string(), json{{"best_epoch", 0}}.dump());
  std::string jsonl;
  for (const json& r : training_log(2, 1)) jsonl += r.dump() + "\n";
  nn::write_file_atomic((dir / "fold_0" / "metrics.jsonl").string(), jsonl);
  nn::write_file_atomic((dir / "fold_0" / "pictures" / "pr_curves.json").string(), curves().dump());
  cv::Mat image(40, 100, CV_8UC3, cv::Scalar(30, 200, 90));
  write_png_atomic((dir / "fold_0" / "pictures" / "umm_000004_overlay.png").string(), image);
  nn::write_file_atomic((dir / "fold_0" / "per_frame.csv").string(),
                        "frame,category,view,threshold,tp,fp,fn,positives,f1_pct,precision_pct,recall_pct\n"
                        "umm_000004,umm,perspective,0.5000,4,6,3,7,50.000000,40.000000,60.000000\n");

  write_report_html(dir.string(), ReportKind::cv);
  const std::string html = nn::read_file((dir / "report.html").string());
  CHECK(external_references(html).empty());
  CHECK(html.find("<h4>umm (fold 0)</h4>") != std::string::npos);
  CHECK(count(html, "src=\"data:image/jpeg;base64,/9j/") == 2);  // the figure and the worst frame's thumbnail
  CHECK(html.find("chosen epoch 1") != std::string::npos);
  CHECK(html.find("per category") != std::string::npos);
  // The picture decodes back to its size and colour.
  const ReportPage page = read_report_page(dir.string(), ReportKind::cv);
  REQUIRE(page.models.size() == 1);
  REQUIRE(page.models[0].folds.size() == 1);
  REQUIRE(page.models[0].folds[0].pictures.size() == 1);
  CHECK(page.models[0].folds[0].pictures[0].category == "umm");
  REQUIRE(page.models[0].folds[0].per_frame.size() == 1);
  CHECK(page.models[0].folds[0].per_frame[0].f1 == Approx(0.5));
  CHECK(page.models[0].folds[0].per_frame[0].recall == Approx(0.6));

  // Malformed files name themselves.
  nn::write_file_atomic((dir / "fold_0" / "per_frame.csv").string(), "frame,category,view,f1,precision\n");
  CHECK_THROWS_WITH(write_report_html(dir.string(), ReportKind::cv),
                    Catch::Contains("per_frame.csv") && Catch::Contains("'recall'"));
  nn::write_file_atomic((dir / "fold_0" / "per_frame.csv").string(), "frame,category,view,f1_pct,precision_pct\n");
  CHECK_THROWS_WITH(write_report_html(dir.string(), ReportKind::cv),
                    Catch::Contains("per_frame.csv") && Catch::Contains("'recall_pct'"));
  nn::write_file_atomic((dir / "fold_0" / "per_frame.csv").string(),
                        "frame,category,view,f1,precision,recall\numm_000004,umm,perspective,x,0.4,0.6\n");
  CHECK_THROWS_WITH(write_report_html(dir.string(), ReportKind::cv),
                    Catch::Contains("per_frame.csv: line 2: field 'f1' is not a number"));
  fs::remove(dir / "fold_0" / "per_frame.csv");
  nn::write_file_atomic((dir / "fold_0" / "metrics.jsonl").string(), "{\"kind\": \"step\"}\n{oops\n");
  CHECK_THROWS_WITH(write_report_html(dir.string(), ReportKind::cv), Catch::Contains("metrics.jsonl: line 2"));
  fs::remove_all(dir);
}

TEST_CASE("eval: PR curves start at their first real point; overlays carry a colour key", "[eval][pictures]") {
  PrCurve curve;
  // Thresholds 255..201 predict nothing (0, 0); below, real points.
  for (int k = 0; k <= 200; ++k) {
    curve.recall[static_cast<std::size_t>(k)] = 1.0 - k / 255.0;
    curve.precision[static_cast<std::size_t>(k)] = 0.5 + k / 600.0;
  }
  const std::vector<int> points = real_curve_points(curve);
  REQUIRE(points.size() == 201);
  CHECK(points.front() == 200);
  CHECK(points.back() == 0);

  const cv::Mat overlay(60, 400, CV_8UC3, cv::Scalar(10, 10, 10));
  const cv::Mat keyed = with_outcome_key(overlay);
  REQUIRE(keyed.cols == 400);
  REQUIRE(keyed.rows > 60);
  CHECK(cv::norm(keyed(cv::Rect(0, 0, 400, 60)), overlay, cv::NORM_INF) == 0);
  int green = 0, blue = 0, red = 0;
  for (int r = 60; r < keyed.rows; ++r)
    for (int c = 0; c < keyed.cols; ++c) {
      const cv::Vec3b p = keyed.at<cv::Vec3b>(r, c);
      green += p == cv::Vec3b(0, 255, 0);
      blue += p == cv::Vec3b(255, 0, 0);
      red += p == cv::Vec3b(0, 0, 255);
    }
  CHECK(green >= 100);
  CHECK(blue >= 100);
  CHECK(red >= 100);
  CHECK_THROWS(with_outcome_key(cv::Mat(10, 10, CV_8U)));
}
