// Cross-validation and ablation report writers: statistics, bold, and the three formats.
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <sstream>

#include "eval/report.h"
#include "nn/atomic_file.h"
#include "tests/test_helpers.h"

using namespace roadfuse;
using namespace roadfuse::eval;
namespace fs = std::filesystem;

namespace {

RoadMetrics metrics(double precision, double recall, double maxf, double ap, double iou) {
  RoadMetrics m;
  m.precision = precision;
  m.recall = recall;
  m.maxf = maxf;
  m.ap = ap;
  m.iou = iou;
  m.threshold = 128 / 255.0;
  m.threshold_byte = 128;
  m.tp = 90;
  m.fp = 5;
  m.fn = 10;
  m.tn = 895;
  m.positives = 100;
  m.negatives = 900;
  m.frames = 7;
  return m;
}

// Model A: MaxF 0.90, 0.92, 0.94 over three folds, precision higher than B's.
// Model B: MaxF 0.95 in every fold (std 0, CV 0).
std::vector<ModelResult> two_models() {
  ModelResult a{"early_rgb_adi", "early", "rgb+adi", {}, ""};
  ModelResult b{"cross_rgb_adi", "cross", "rgb+adi", {}, ""};
  const double a_maxf[] = {0.90, 0.92, 0.94};
  for (int k = 0; k < 3; ++k) {
    FoldResult fa, fb;
    fa.fold = fb.fold = k;
    fa.perspective["all"] = metrics(0.99, 0.85, a_maxf[k], 0.93, 0.80);
    fa.perspective["um"] = metrics(0.98, 0.84, a_maxf[k] - 0.01, 0.92, 0.79);
    fb.perspective["all"] = metrics(0.96, 0.94, 0.95, 0.97, 0.90 + 0.01 * k);
    fb.bev["all"] = metrics(0.90, 0.90, 0.90, 0.91, 0.82);
    a.folds.push_back(fa);
    b.folds.push_back(fb);
  }
  return {a, b};
}

std::vector<std::string> split(const std::string& line, char sep) {
  std::vector<std::string> out;
  std::string field;
  std::istringstream in(line);
  while (std::getline(in, field, sep)) out.push_back(field);
  if (!line.empty() && line.back() == sep) out.push_back("");
  return out;
}

}  // namespace

TEST_CASE("eval: mean, sample std and CV over folds", "[eval][report]") {
  Statistic s = summarize({0.90, 0.92, 0.94});
  CHECK(s.count == 3);
  CHECK(s.mean == Approx(0.92).margin(1e-15));
  REQUIRE(s.std);
  CHECK(*s.std == Approx(0.02).margin(1e-12));  // sqrt((0.02^2 + 0 + 0.02^2) / (3 - 1))
  REQUIRE(s.cv);
  CHECK(*s.cv == Approx(0.02 / 0.92 * 100).margin(1e-9));

  Statistic one = summarize({0.5});
  CHECK(one.mean == 0.5);
  CHECK_FALSE(one.std);
  CHECK_FALSE(one.cv);
  Statistic zero = summarize({0.0, 0.0});
  REQUIRE(zero.std);
  CHECK(*zero.std == 0.0);
  CHECK_FALSE(zero.cv);  // mean 0: CV undefined
  CHECK(summarize({}).count == 0);
}

TEST_CASE("eval: report.md bolds the highest mean of each metric, not CV", "[eval][report]") {
  const auto models = two_models();
  ReportOptions options;
  options.title = "CV test";
  const std::string md = report_markdown(models, options);
  INFO(md);
  CHECK(md.find("# CV test") != std::string::npos);
  CHECK(md.find("| Model | PRE | PRE CV | REC | REC CV | MaxF | MaxF CV | AP | AP CV | IoU | IoU CV |") !=
        std::string::npos);
  // Headline rows: A wins PRE (99.00), B wins REC and MaxF; no CV is bold (B's 0.00 neither).
  CHECK(md.find("| early_rgb_adi | **99.00** | 0.00 | 85.00 | 0.00 | 92.00 | 2.17 |") !=
        std::string::npos);
  CHECK(md.find("| cross_rgb_adi | 96.00 | 0.00 | **94.00** | 0.00 | **95.00** | 0.00 |") !=
        std::string::npos);
  // Per-category and BEV sections, and per-fold tables with the thresholds.
  CHECK(md.find("## um, perspective view") != std::string::npos);
  CHECK(md.find("## all, bird's-eye view") != std::string::npos);
  CHECK(md.find("### early_rgb_adi: all, perspective view") != std::string::npos);
  CHECK(md.find("| 1 | 7 | 99.00 | 85.00 | 92.00 | 93.00 | 80.00 | 0.5020 |") != std::string::npos);
  CHECK(md.find("| CV | ") != std::string::npos);
}

TEST_CASE("eval: report files are written and parse back", "[eval][report]") {
  const std::string dir = roadfuse::test::fresh_dir("eval_report");
  auto models = two_models();
  models.push_back(ModelResult{"late_rgb_alt", "late", "rgb+alt", {}, "NaN loss at epoch 3"});
  write_report(dir, models);
  for (const char* name : {"report.md", "report.csv", "report.json", "report.tex"})
    CHECK(fs::is_regular_file(dir + "/" + name));
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    (void)e;
    ++files;
  }
  CHECK(files == 4);  // no temp files left behind

  // JSON: fractions, summaries, null std for undefined values, metrics round-trip.
  const auto j = nlohmann::json::parse(nn::read_file(dir + "/report.json"));
  REQUIRE(j["models"].size() == 3);
  const auto& a = j["models"][0];
  CHECK(a["name"] == "early_rgb_adi");
  CHECK(a["summary"]["perspective"]["all"]["maxf"]["mean"].get<double>() == Approx(0.92));
  CHECK(a["summary"]["perspective"]["all"]["maxf"]["std"].get<double>() == Approx(0.02));
  CHECK(a["summary"]["perspective"]["all"]["maxf"]["cv"].get<double>() == Approx(2.1739130435));
  CHECK(a["summary"]["perspective"]["all"]["maxf"]["count"] == 3);
  CHECK_FALSE(a["folds"][0].contains("bev"));
  CHECK(j["models"][1]["summary"]["bev"]["all"]["maxf"]["cv"].get<double>() == 0.0);
  CHECK(j["models"][2]["error"] == "NaN loss at epoch 3");
  CHECK(a["error"].is_null());
  const RoadMetrics back = metrics_from_json(a["folds"][2]["perspective"]["all"], "report.json");
  const RoadMetrics& orig = models[0].folds[2].perspective.at("all");
  CHECK(back.maxf == orig.maxf);
  CHECK(back.tp == orig.tp);
  CHECK(back.threshold_byte == orig.threshold_byte);
  CHECK(back.frames == orig.frames);
  CHECK_THROWS_WITH(metrics_from_json(nlohmann::json{{"maxf", 1.0}}, "runs/x/metrics.json"),
                    Catch::Contains("runs/x/metrics.json") && Catch::Contains("'ap'"));

  // CSV: percent, a row per fold plus mean/std/cv.
  std::istringstream csv(nn::read_file(dir + "/report.csv"));
  std::string line;
  std::getline(csv, line);
  const auto header = split(line, ',');
  auto column = [&](const std::string& name) {
    return static_cast<size_t>(std::find(header.begin(), header.end(), name) - header.begin());
  };
  REQUIRE(column("maxf_pct") < header.size());
  int rows = 0;
  bool saw_mean = false, saw_cv = false, saw_fold = false, saw_failed = false;
  while (std::getline(csv, line)) {
    const auto f = split(line, ',');
    REQUIRE(f.size() == header.size());
    ++rows;
    if (f[0] != "early_rgb_adi" || f[column("view")] != "perspective" || f[column("category")] != "all") {
      if (f[0] == "late_rgb_alt") saw_failed = f[column("error")] == "NaN loss at epoch 3";
      continue;
    }
    const std::string fold = f[column("fold")];
    if (fold == "mean") {
      saw_mean = true;
      CHECK(std::stod(f[column("maxf_pct")]) == Approx(92.0).margin(1e-6));
    } else if (fold == "cv") {
      saw_cv = true;
      CHECK(std::stod(f[column("maxf_pct")]) == Approx(2.173913).margin(1e-6));
    } else if (fold == "1") {
      saw_fold = true;
      CHECK(std::stod(f[column("maxf_pct")]) == Approx(92.0).margin(1e-6));
      CHECK(f[column("tp")] == "90");
    }
  }
  CHECK(saw_mean);
  CHECK(saw_cv);
  CHECK(saw_fold);
  CHECK(saw_failed);
  // A: perspective all + um (3 folds + 3 summary rows each); B: perspective all and bev all; C: 1.
  CHECK(rows == 4 * 6 + 1);

  const std::string md = nn::read_file(dir + "/report.md");
  CHECK(md.find("| late_rgb_alt | failed: NaN loss at epoch 3 |") != std::string::npos);
  fs::remove_all(dir);
}

TEST_CASE("eval: ablation table has topology and inputs columns", "[eval][report]") {
  const std::string dir = roadfuse::test::fresh_dir("eval_ablation");
  write_ablation_report(dir, two_models(), "Table 4.1 demo");
  const std::string md = nn::read_file(dir + "/ablation.md");
  CHECK(md.find("# Table 4.1 demo") != std::string::npos);
  CHECK(md.find("| Topology | Inputs | PRE |") != std::string::npos);
  CHECK(md.find("| early | rgb+adi | **99.00** |") != std::string::npos);
  CHECK(md.find("| cross | rgb+adi | 96.00 |") != std::string::npos);
  CHECK(nlohmann::json::parse(nn::read_file(dir + "/ablation.json"))["models"].size() == 2);
  CHECK(fs::is_regular_file(dir + "/ablation.csv"));
  CHECK_THROWS_WITH(write_report(dir + "/no/such/folder", two_models()),
                    Catch::Contains("no/such/folder"));
  fs::remove_all(dir);
}
