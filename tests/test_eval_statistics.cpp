// Statistics of paired samples (eval/statistics.h) against SciPy 1.10's numbers
// (tests/data/stats/, written by scripts/make_stats_fixtures.py), the paired bootstrap over test
// frames, per-frame counts (eval/per_frame.h), degenerate models (eval/degenerate.h) and the
// report rules built on them (bold, "better than", report.tex).
#include <catch2/catch.hpp>

#include <unistd.h>

#include <cmath>
#include <iomanip>
#include <filesystem>
#include <limits>

#include "eval/comparison.h"
#include "eval/degenerate.h"
#include "eval/per_frame.h"
#include "eval/report.h"
#include "eval/statistics.h"
#include "nn/atomic_file.h"
#include "nn/rng.h"
#include "nn/threads.h"

using namespace roadfuse;
using namespace roadfuse::eval;
namespace fs = std::filesystem;

namespace {

nlohmann::json fixture(const std::string& name) {
  return nlohmann::json::parse(nn::read_file(std::string(ROADFUSE_TEST_DATA) + "/stats/" + name));
}

// A fixture number: null is NaN, "inf"/"-inf" the infinities.
double number(const nlohmann::json& j) {
  if (j.is_null()) return std::numeric_limits<double>::quiet_NaN();
  if (j.is_string()) return j == "inf" ? std::numeric_limits<double>::infinity() : -std::numeric_limits<double>::infinity();
  return j.get<double>();
}

bool close(double got, double want, double relative) {
  if (std::isinf(want)) return got == want;
  return std::fabs(got - want) <= relative * std::max(std::fabs(want), 1e-300);
}

std::vector<double> doubles(const nlohmann::json& j) { return j.get<std::vector<double>>(); }

// A frame with `road` and `other` valid pixels, of which the share `miss` of road pixels gets a
// low probability and the share `false_alarm` of the others a high one.
RoadHistogram frame(int64_t road, int64_t other, double miss, double false_alarm) {
  RoadHistogram h;
  const int64_t missed = static_cast<int64_t>(std::llround(miss * static_cast<double>(road)));
  const int64_t alarms = static_cast<int64_t>(std::llround(false_alarm * static_cast<double>(other)));
  h.road[230] = road - missed;
  h.road[40] = missed;
  h.non_road[20] = other - alarms;
  h.non_road[200] = alarms;
  return h;
}

// `n` frames of a model whose error rates vary per frame around `error` (seeded).
std::vector<FrameHistogram> model_frames(int n, double error, uint64_t seed, uint64_t truth_seed = 7) {
  nn::Rng truth(truth_seed), noise(seed);
  std::vector<FrameHistogram> out;
  for (int i = 0; i < n; ++i) {
    const int64_t road = 2000 + truth.below(4000);
    const int64_t other = 8000 + truth.below(6000);
    const double e = std::clamp(error + 0.03 * (noise.uniform() - 0.5), 0.0, 1.0);
    const double f = std::clamp(error / 3 + 0.01 * (noise.uniform() - 0.5), 0.0, 1.0);
    out.push_back({"frame_" + std::to_string(100 + i), i % 2 ? "um" : "uu", frame(road, other, e, f)});
  }
  return out;
}

RoadMetrics scored(double precision, double recall, double maxf, int64_t positives, int64_t negatives) {
  RoadMetrics m;
  m.precision = precision;
  m.recall = recall;
  m.maxf = maxf;
  m.ap = maxf;
  m.iou = maxf * 0.9;
  m.positives = positives;
  m.negatives = negatives;
  m.tp = static_cast<int64_t>(recall * static_cast<double>(positives));
  m.fn = positives - m.tp;
  m.fp = precision > 0 ? static_cast<int64_t>(static_cast<double>(m.tp) / precision) - m.tp : 0;
  m.tn = negatives - m.fp;
  m.frames = 10;
  m.threshold_byte = 100;
  m.threshold = 100 / 255.0;
  return m;
}

ModelResult model(const std::string& name, const std::vector<RoadMetrics>& folds) {
  ModelResult m;
  m.name = name;
  for (std::size_t k = 0; k < folds.size(); ++k) {
    FoldResult f;
    f.fold = static_cast<int>(k);
    f.perspective["all"] = folds[k];
    m.folds.push_back(f);
  }
  return m;
}

std::string temp_dir(const std::string& name) {
  fs::path p = fs::temp_directory_path() / ("roadfuse_test_stats_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p.string();
}

}  // namespace

TEST_CASE("statistics: Student t quantile, cdf and incomplete beta match SciPy", "[eval][statistics]") {
  const nlohmann::json f = fixture("t_distribution.json");
  REQUIRE(f["t_ppf"].size() > 100);
  // SciPy 1.10's t.ppf (cephes' incbi) is good to about 5e-9 relative; ours is checked to 1e-13
  // against the closed forms and the round trip below.
  for (const auto& c : f["t_ppf"]) {
    const double p = c["p"], dof = c["dof"], want = number(c["value"]);
    const double got = student_t_quantile(p, dof);
    INFO("t.ppf(" << p << ", " << dof << ") = " << std::setprecision(17) << want << ", got " << got
                    << " (relative " << std::fabs(got - want) / std::fabs(want) << ")");
    if (p == 0.5) CHECK(got == 0);  // SciPy: 7e-17
    else CHECK(close(got, want, 1e-8));
    // The round trip through the cdf, which matches SciPy to 1e-11 (below).
    CHECK(close(student_t_cdf(got, dof), p, 1e-13));
  }
  for (const auto& c : f["t_cdf"]) {
    const double t = c["t"], dof = c["dof"];
    INFO("t.cdf(" << t << ", " << dof << ")");
    CHECK(close(student_t_cdf(t, dof), number(c["cdf"]), 1e-11));
    CHECK(close(student_t_sf(t, dof), number(c["sf"]), 1e-11));
  }
  for (const auto& c : f["incomplete_beta"]) {
    const double a = c["a"], b = c["b"], x = c["x"], want = number(c["value"]);
    INFO("betainc(" << a << ", " << b << ", " << x << ")");
    CHECK(close(regularized_incomplete_beta(a, b, x), want, 1e-12));
  }
  // Closed forms: 1 degree of freedom tan(pi (p - 1/2)) = -1 / tan(pi p); 2: (2p - 1) / sqrt(2 p (1 - p));
  // 4: with a = 4 p (1 - p) and q = cos(acos(sqrt(a)) / 3) / sqrt(a), sign(p - 1/2) 2 sqrt(q - 1).
  for (double p : {1e-10, 1e-6, 0.001, 0.025, 0.1, 0.3, 0.45, 0.55, 0.7, 0.9, 0.975, 0.999, 0.999999}) {
    INFO("p = " << p);
    CHECK(close(student_t_quantile(p, 1), p < 0.5 ? -1 / std::tan(M_PI * p) : 1 / std::tan(M_PI * (1 - p)), 1e-13));
    CHECK(close(student_t_quantile(p, 2), (2 * p - 1) / std::sqrt(2 * p * (1 - p)), 1e-13));
    const double a = 4 * p * (1 - p);
    const double q = std::cos(std::acos(std::sqrt(a)) / 3) / std::sqrt(a);
    CHECK(close(student_t_quantile(p, 4), (p < 0.5 ? -2 : 2) * std::sqrt(q - 1), 1e-12));
  }
  // The two-sided 95 % value for 5 folds (4 degrees of freedom).
  CHECK(student_t_quantile(0.975, 4) == Approx(2.7764451051977987).epsilon(1e-14));
  CHECK_THROWS_WITH(student_t_quantile(1.0, 4), Catch::Contains("(0, 1)"));
  CHECK_THROWS_WITH(student_t_quantile(0.5, 0), Catch::Contains("degrees of freedom"));
}

TEST_CASE("statistics: paired t-test, interval and Wilcoxon match SciPy's ttest_rel and wilcoxon",
          "[eval][statistics]") {
  const nlohmann::json f = fixture("paired_tests.json");
  REQUIRE(f["cases"].size() >= 15);
  int exact = 0, approx = 0, undefined_t = 0;
  for (const auto& c : f["cases"]) {
    const std::vector<double> a = doubles(c["a"]), b = doubles(c["b"]);
    INFO(c["name"].get<std::string>());
    const PairedDifference d = paired_difference(a, b);
    CHECK(close(d.mean, number(c["mean_difference"]), 1e-12));
    REQUIRE(d.sd);
    CHECK(std::fabs(*d.sd - number(c["sd_difference"])) <= 1e-12 * std::max(1.0, std::fabs(*d.sd)));
    REQUIRE(d.ci_low);
    // The half width carries SciPy's t.ppf error (up to 5e-9 relative, see above).
    const double half = 0.5 * (number(c["ci95"][1]) - number(c["ci95"][0]));
    CHECK(std::fabs(*d.ci_low - number(c["ci95"][0])) <= 1e-8 * half + 1e-15);
    CHECK(std::fabs(*d.ci_high - number(c["ci95"][1])) <= 1e-8 * half + 1e-15);

    const TestResult t = paired_t_test(a, b);
    const double t_want = number(c["ttest_rel"]["statistic"]), p_want = number(c["ttest_rel"]["pvalue"]);
    REQUIRE(t.statistic);
    REQUIRE(t.p_value);
    CHECK(close(*t.statistic, t_want, 1e-9));
    CHECK(close(*t.p_value, p_want, 1e-9));
    if (std::isinf(t_want)) ++undefined_t;

    const TestResult w = wilcoxon_signed_rank(a, b);
    REQUIRE(w.p_value);
    CHECK(*w.statistic == number(c["wilcoxon"]["statistic"]));
    CHECK(close(*w.p_value, number(c["wilcoxon"]["pvalue"]), 1e-9));
    CHECK(w.exact == c["exact"].get<bool>());
    (w.exact ? exact : approx) += 1;
  }
  CHECK(exact >= 10);  // n <= 50 without zeros, ties included
  CHECK(approx >= 3);  // zeros, and 51 pairs
  CHECK(undefined_t == 1);
  for (const auto& [n, pmf] : f["wilcoxon_null"].items()) {
    const std::vector<double> want = doubles(pmf);
    CHECK(wilcoxon_null_distribution(std::stoi(n)) == want);
  }
}

TEST_CASE("statistics: five folds bound what the tests can say", "[eval][statistics]") {
  // Every difference positive: the smallest two-sided Wilcoxon p with 5 pairs, 2 / 2^5.
  const std::vector<double> a = {0.97, 0.96, 0.98, 0.965, 0.975}, b = {0.90, 0.91, 0.89, 0.92, 0.905};
  const TestResult w = wilcoxon_signed_rank(a, b);
  REQUIRE(w.p_value);
  CHECK(*w.p_value == 0.0625);
  CHECK(w.exact);
  const TestResult t = paired_t_test(a, b);
  REQUIRE(t.p_value);
  CHECK(*t.p_value < 0.01);
  // Undefined cases say so instead of returning a number.
  const TestResult same = paired_t_test(a, a);
  CHECK_FALSE(same.p_value);
  CHECK(same.note == "every difference is 0");
  CHECK_FALSE(wilcoxon_signed_rank(a, a).p_value);
  CHECK_FALSE(paired_t_test({0.9}, {0.8}).p_value);
  const PairedDifference one = paired_difference({0.9}, {0.8});
  CHECK(one.mean == Approx(0.1));
  CHECK_FALSE(one.ci_low);
  CHECK_FALSE(one.excludes_zero());
  CHECK_THROWS_WITH(paired_t_test({0.9, 0.8}, {0.8}), Catch::Contains("different lengths"));
  CHECK_THROWS_WITH(wilcoxon_signed_rank({0.9, NAN}, {0.8, 0.7}), Catch::Contains("non-finite"));
}

TEST_CASE("statistics: ranks and quantiles as SciPy and numpy", "[eval][statistics]") {
  CHECK(average_ranks({3.0, 1.0, 3.0, 2.0, 3.0}) == std::vector<double>{4, 1, 4, 2, 4});
  CHECK(average_ranks({}).empty());
  const std::vector<double> v = {1, 2, 3, 4, 5};
  CHECK(sorted_quantile(v, 0.0) == 1);
  CHECK(sorted_quantile(v, 1.0) == 5);
  CHECK(sorted_quantile(v, 0.025) == Approx(1.1));  // numpy.percentile(v, 2.5)
  CHECK(sorted_quantile(v, 0.5) == 3);
}

TEST_CASE("statistics: the paired bootstrap over test frames", "[eval][statistics][bootstrap]") {
  BootstrapOptions options;
  options.resamples = 2000;  // 10,000 by default; fewer keep the test quick
  options.seed = 12;

  SECTION("seeded: the same seed gives the same numbers at any thread count, another seed others") {
    const auto a = model_frames(40, 0.06, 1), b = model_frames(40, 0.07, 2);
    const int threads = nn::num_threads();
    nn::set_num_threads(1);
    const BootstrapResult one = paired_bootstrap_maxf(a, b, options);
    nn::set_num_threads(std::max(2, threads));
    const BootstrapResult two = paired_bootstrap_maxf(a, b, options);
    nn::set_num_threads(threads);
    CHECK(one.ci_low == two.ci_low);
    CHECK(one.ci_high == two.ci_high);
    CHECK(one.share_at_or_below_zero == two.share_at_or_below_zero);
    options.seed = 13;
    const BootstrapResult other = paired_bootstrap_maxf(a, b, options);
    CHECK(other.ci_low != one.ci_low);
    CHECK(other.observed == one.observed);
    CHECK(one.resamples == 2000);
    CHECK(one.frames == 40);
  }

  SECTION("the observed difference is that of the pooled MaxF") {
    const auto a = model_frames(30, 0.05, 3), b = model_frames(30, 0.08, 4);
    RoadHistogram pa, pb;
    for (const auto& f : a) pa += f.histogram;
    for (const auto& f : b) pb += f.histogram;
    const BootstrapResult r = paired_bootstrap_maxf(a, b, options);
    CHECK(r.observed == metrics_from_histogram(pa).maxf - metrics_from_histogram(pb).maxf);
    // Pairing is by frame id, not by position.
    auto shuffled = b;
    std::reverse(shuffled.begin(), shuffled.end());
    const BootstrapResult s = paired_bootstrap_maxf(a, shuffled, options);
    CHECK(s.ci_low == r.ci_low);
    CHECK(s.ci_high == r.ci_high);
  }

  SECTION("identical models: the interval is [0, 0] and every resample is <= 0") {
    const auto a = model_frames(25, 0.06, 5);
    const BootstrapResult r = paired_bootstrap_maxf(a, a, options);
    CHECK(r.observed == 0);
    CHECK(r.ci_low == 0);
    CHECK(r.ci_high == 0);
    CHECK(r.share_at_or_below_zero == 1.0);
    CHECK_FALSE(r.excludes_zero());
  }

  SECTION("two models of the same quality: the interval contains 0") {
    const auto a = model_frames(60, 0.06, 6), b = model_frames(60, 0.06, 8);
    const BootstrapResult r = paired_bootstrap_maxf(a, b, options);
    INFO("observed " << r.observed << " CI [" << r.ci_low << ", " << r.ci_high << "]");
    CHECK(r.ci_low < 0);
    CHECK(r.ci_high > 0);
    CHECK_FALSE(r.excludes_zero());
    CHECK(r.share_at_or_below_zero > 0.025);
    CHECK(r.share_at_or_below_zero < 0.975);
  }

  SECTION("one model clearly better: the interval excludes 0") {
    const auto a = model_frames(60, 0.03, 9), b = model_frames(60, 0.09, 10);
    const BootstrapResult r = paired_bootstrap_maxf(a, b, options);
    INFO("observed " << r.observed << " CI [" << r.ci_low << ", " << r.ci_high << "]");
    CHECK(r.observed > 0);
    CHECK(r.ci_low > 0);
    CHECK(r.ci_low <= r.observed);
    CHECK(r.ci_high >= r.observed);
    CHECK(r.excludes_zero());
    CHECK(r.share_at_or_below_zero == 0.0);
    // And the other way round, the mirror image.
    const BootstrapResult m = paired_bootstrap_maxf(b, a, options);
    CHECK(m.ci_high < 0);
    CHECK(m.share_at_or_below_zero == 1.0);
  }

  SECTION("other frames or another ground truth are refused, naming the frame") {
    auto a = model_frames(10, 0.05, 11), b = model_frames(10, 0.05, 12);
    b[3].frame = "frame_999";
    CHECK_THROWS_WITH(paired_bootstrap_maxf(a, b, options), Catch::Contains("frame_103") && Catch::Contains("same frames"));
    b = model_frames(10, 0.05, 12, /*truth_seed=*/8);
    CHECK_THROWS_WITH(paired_bootstrap_maxf(a, b, options), Catch::Contains("another ground truth"));
    b = a;
    b.push_back(a[0]);
    CHECK_THROWS_WITH(paired_bootstrap_maxf(a, b, options), Catch::Contains("listed twice"));
    CHECK_THROWS(paired_bootstrap_maxf({}, {}, options));
  }

  SECTION("the plan: each resample draws as many frames as there are") {
    const BootstrapPlan plan = make_bootstrap_plan(17, 50, 3);
    REQUIRE(plan.multiplicity.size() == 17 * 50);
    for (int r = 0; r < 50; ++r) {
      uint32_t drawn = 0;
      for (int i = 0; i < 17; ++i) drawn += plan.multiplicity[static_cast<std::size_t>(r * 17 + i)];
      CHECK(drawn == 17);
    }
    CHECK(make_bootstrap_plan(17, 50, 3).multiplicity == plan.multiplicity);
  }
}

TEST_CASE("per-frame: scores at the threshold, per_frame.csv and the counts file", "[eval][per_frame]") {
  const RoadHistogram h = frame(1000, 3000, 0.1, 0.02);  // 900 at byte 230, 100 at 40; 60 alarms at 200
  const FrameScore s = frame_score(h, 100);
  CHECK(s.tp == 900);
  CHECK(s.fp == 60);
  CHECK(s.fn == 100);
  CHECK(s.precision == Approx(900.0 / 960));
  CHECK(s.recall == Approx(0.9));
  CHECK(s.f1 == Approx(2 * (900.0 / 960) * 0.9 / (900.0 / 960 + 0.9)));
  const FrameScore none = frame_score(RoadHistogram{}, 0);
  CHECK(none.f1 == 0);
  CHECK(none.precision == 0);

  std::vector<FrameCounts> frames = {{"um_000001", "um", h, std::nullopt}, {"uu_000002", "uu", frame(500, 500, 0, 0), h}};
  const std::string csv = per_frame_csv(frames, 100, 201);
  INFO(csv);
  CHECK(csv.rfind("frame,category,view,threshold,tp,fp,fn,positives,f1_pct,precision_pct,recall_pct\n", 0) == 0);
  CHECK(csv.find("um_000001,um,perspective,0.3922,900,60,100,1000,") != std::string::npos);
  CHECK(csv.find("uu_000002,uu,perspective,0.3922,500,0,0,500,100.000000,100.000000,100.000000\n") != std::string::npos);
  CHECK(csv.find("uu_000002,uu,bev,0.7882,900,0,100,1000,") != std::string::npos);  // alarms at 200 < 201
  CHECK(csv.find("um_000001,um,bev") == std::string::npos);
  CHECK_THROWS_WITH(per_frame_csv(frames, 100), Catch::Contains("uu_000002") && Catch::Contains("BEV threshold"));
  CHECK_THROWS_WITH(per_frame_csv(frames, 256, 1), Catch::Contains("0..255"));

  const std::string dir = temp_dir("per_frame");
  write_frame_counts(dir + "/" + kPerFrameCounts, frames);
  const std::vector<FrameCounts> back = read_frame_counts(dir + "/" + kPerFrameCounts);
  REQUIRE(back.size() == 2);
  CHECK(back[0].frame == "um_000001");
  CHECK(back[0].perspective.road == h.road);
  CHECK(back[0].perspective.non_road == h.non_road);
  CHECK_FALSE(back[0].bev);
  REQUIRE(back[1].bev);
  CHECK(back[1].bev->road == h.road);
  CHECK(view_frames(back, "bev").size() == 1);
  CHECK(view_frames(back, "perspective").size() == 2);

  nlohmann::json bad = frame_counts_to_json(frames);
  bad["frames"][1]["perspective"]["road"][7] = -1;
  CHECK_THROWS_WITH(frame_counts_from_json(bad, "fold_0/per_frame_counts.json"),
                    Catch::Contains("fold_0/per_frame_counts.json") && Catch::Contains("frames[1].perspective.road[7]"));
  bad = frame_counts_to_json(frames);
  bad["frames"][0]["perspective"]["non_road"].erase(0);
  CHECK_THROWS_WITH(frame_counts_from_json(bad, "x.json"), Catch::Contains("non_road") && Catch::Contains("256"));
  bad = frame_counts_to_json(frames);
  bad["version"] = 2;
  CHECK_THROWS_WITH(frame_counts_from_json(bad, "x.json"), Catch::Contains("version"));
  nn::write_file_atomic(dir + "/broken.json", "{\"format\": ");
  CHECK_THROWS_WITH(read_frame_counts(dir + "/broken.json"), Catch::Contains("broken.json"));
  fs::remove_all(dir);

  // Summing over folds: the same frames in every fold, else an error naming the fold.
  const auto fold0 = model_frames(5, 0.05, 1), fold1 = model_frames(5, 0.08, 2);
  const auto sum = sum_over_folds({fold1, fold0}, "early");
  REQUIRE(sum.size() == 5);
  CHECK(sum[0].frame == "frame_100");
  CHECK(sum[0].histogram.positives() == 2 * fold0[0].histogram.positives());
  auto fewer = fold1;
  fewer.pop_back();
  CHECK_THROWS_WITH(sum_over_folds({fold0, fewer}, "early"), Catch::Contains("early: fold 1 has 4 test frames"));
  auto other_truth = model_frames(5, 0.05, 1, /*truth_seed=*/9);
  CHECK_THROWS_WITH(sum_over_folds({fold0, other_truth}, "early"), Catch::Contains("another ground truth"));
}

TEST_CASE("degenerate: constant predictions and all-road models are flagged with the reason", "[eval][degenerate]") {
  // Road share 30 %: all road gives precision 30 %, recall 100 %.
  RoadMetrics all_road = scored(0.30, 1.0, 0.4615, 300, 700);
  all_road.tp = 300;
  all_road.fp = 700;
  all_road.fn = 0;
  all_road.tn = 0;
  DegenerateCheck c = check_degenerate(all_road);
  CHECK(c.degenerate);
  CHECK(c.reason.find("road everywhere") != std::string::npos);

  // Nearly all road: recall 99.95 %, precision 30.4 % (within 0.5 points of the share).
  RoadMetrics nearly = scored(0.304, 0.9995, 0.466, 300000, 700000);
  nearly.tn = 10;
  c = check_degenerate(nearly);
  CHECK(c.degenerate);
  CHECK(c.reason == "recall 99.95 % with precision 30.40 %, the road share 30.00 % (all road)");

  // Precision 0.6 points above the share, or recall 99.8 %: a model, not a constant.
  RoadMetrics above = nearly;
  above.precision = 0.306;
  CHECK_FALSE(check_degenerate(above).degenerate);
  RoadMetrics lower_recall = nearly;
  lower_recall.recall = 0.998;
  CHECK_FALSE(check_degenerate(lower_recall).degenerate);
  CHECK_FALSE(check_degenerate(scored(0.95, 0.96, 0.955, 300, 700)).degenerate);

  RoadMetrics no_road = scored(0, 0, 0, 300, 700);
  no_road.tp = no_road.fp = 0;
  no_road.fn = 300;
  no_road.tn = 700;
  CHECK(check_degenerate(no_road).reason == "predicts no road at its MaxF threshold");
  // No road in the test set: nothing to judge.
  CHECK_FALSE(check_degenerate(scored(0, 0, 0, 0, 700)).degenerate);

  // A constant probability map over the test set, from the counts.
  RoadHistogram constant;
  constant.road[128] = 300;
  constant.non_road[128] = 700;
  c = check_degenerate(constant);
  CHECK(c.degenerate);
  CHECK(c.reason.find("byte 128") != std::string::npos);
  CHECK_FALSE(check_degenerate(frame(300, 700, 0.1, 0.1)).degenerate);

  // A model: degenerate when any fold is, naming the folds.
  const RoadMetrics good = scored(0.95, 0.96, 0.955, 300, 700);
  ModelDegeneracy m = check_degenerate(model("rgb", {good, all_road, good, all_road, good}));
  CHECK(m.degenerate);
  CHECK(m.folds == std::vector<int>{1, 3});
  CHECK(m.reason.rfind("folds 1, 3 of 5: predicts road everywhere", 0) == 0);
  CHECK_FALSE(check_degenerate(model("adi", {good, good})).degenerate);
  ModelResult failed;
  failed.name = "broken";
  failed.error = "NaN loss";
  CHECK_FALSE(check_degenerate(failed).degenerate);
  // Counts that are constant flag a fold whose metrics alone would pass.
  ModelResult counted = model("alt", {good});
  counted.folds[0].frames = {{"f1", "um", constant}};
  CHECK(check_degenerate(counted).degenerate);
}

TEST_CASE("report rules: bold only among non-degenerate models, none for one model", "[eval][report][statistics]") {
  const RoadMetrics good1 = scored(0.950, 0.960, 0.9550, 300, 700);
  const RoadMetrics good2 = scored(0.940, 0.950, 0.9450, 300, 700);
  RoadMetrics all_road = scored(0.30, 1.0, 0.9990, 300, 700);  // an impossible MaxF, the highest
  all_road.fn = all_road.tn = 0;
  std::vector<ModelResult> models = {model("early", {good1, good1, good1}), model("late", {good2, good2, good2}),
                                     model("collapsed", {all_road, all_road, all_road})};
  ReportOptions options;
  options.bootstrap_resamples = 0;
  const std::string md = report_markdown(models, options);
  INFO(md);
  // The collapsed model has the highest MaxF and REC, yet early's are bold.
  CHECK(md.find("| collapsed (degenerate) | 30.00 | 0.00 | 100.00 | 0.00 | 99.90 | 0.00 |") != std::string::npos);
  CHECK(md.find("| early | **95.00** | 0.00 | **96.00** | 0.00 | **95.50** | 0.00 |") != std::string::npos);
  CHECK(md.find("| late | 94.00 | 0.00 | 95.00 | 0.00 | 94.50 |") != std::string::npos);
  CHECK(md.find("- collapsed: folds 0, 1, 2 of 3: predicts road everywhere") != std::string::npos);
  const nlohmann::json j = report_json(models, options);
  CHECK(j["models"][2]["degenerate"]["flag"] == true);
  CHECK(j["models"][2]["degenerate"]["folds"] == nlohmann::json::array({0, 1, 2}));
  CHECK(j["models"][0]["degenerate"]["flag"] == false);

  // One model: nothing is bold, and the text says why.
  const std::string single = report_markdown({models[0]}, options);
  CHECK(single.find("**") == std::string::npos);
  CHECK(single.find("One model, so nothing is compared and nothing is bold.") != std::string::npos);
  CHECK(single.find("Which differences are real") == std::string::npos);
  CHECK(report_json({models[0]}, options)["comparisons"].empty());
  // A model and a failed one: still nothing to compare.
  ModelResult failed;
  failed.name = "broken";
  failed.error = "NaN loss";
  CHECK(report_markdown({models[0], failed}, options).find("**") == std::string::npos);
}

TEST_CASE("report rules: 'better than' only where the interval excludes 0", "[eval][report][statistics]") {
  // Five folds. strong beats weak on every fold by about 1.5 points; noisy differs from weak
  // by +-0.5 with a mean near 0.
  const double strong[] = {0.965, 0.962, 0.968, 0.960, 0.966};
  const double weak[] = {0.950, 0.948, 0.952, 0.946, 0.951};
  const double noisy[] = {0.955, 0.944, 0.957, 0.941, 0.953};
  auto make = [](const std::string& name, const double* maxf) {
    std::vector<RoadMetrics> folds;
    for (int k = 0; k < 5; ++k) folds.push_back(scored(maxf[k], maxf[k], maxf[k], 300, 700));
    ModelResult m = model(name, folds);
    m.topology = name;
    m.inputs = "rgb";
    return m;
  };
  const std::vector<ModelResult> models = {make("weak", weak), make("strong", strong), make("noisy", noisy)};
  const std::vector<PairComparison> pairs = compare_models(models);
  REQUIRE(pairs.size() == 3);
  // weak vs strong: strong is A (higher mean), better.
  CHECK(pairs[0].a == 1);
  CHECK(pairs[0].b == 0);
  CHECK(pairs[0].difference.mean == Approx(0.0148));
  CHECK(pairs[0].a_better());
  REQUIRE(pairs[0].wilcoxon.p_value);
  CHECK(*pairs[0].wilcoxon.p_value == 0.0625);
  CHECK_FALSE(pairs[0].bootstrap);  // no per-frame counts
  // weak vs noisy: the interval contains 0.
  CHECK_FALSE(pairs[1].a_better());
  REQUIRE(pairs[1].difference.ci_low);
  CHECK(*pairs[1].difference.ci_low < 0);
  CHECK(pairs[2].a == 1);
  CHECK(pairs[2].a_better());

  ReportOptions options;
  options.ablation = true;
  const std::string md = report_markdown(models, options);
  INFO(md);
  CHECK(md.find("## Which differences are real: test MaxF, all, perspective view") != std::string::npos);
  CHECK(md.find("| strong / rgb | weak / rgb | 5 | 1.48 | [") != std::string::npos);
  CHECK(md.find("| 0.0625 | – | **yes** |") != std::string::npos);
  CHECK(md.find("- strong / rgb: better than weak / rgb, noisy / rgb") != std::string::npos);
  CHECK(md.find("- weak / rgb: better than") == std::string::npos);
  const nlohmann::json j = report_json(models, options);
  REQUIRE(j["comparisons"].size() == 3);
  CHECK(j["comparisons"][0]["a"] == "strong");
  CHECK(j["comparisons"][0]["a_better"] == true);
  CHECK(j["comparisons"][0]["better_by"] == "folds");
  CHECK(j["comparisons"][0]["wilcoxon"]["p"].get<double>() == 0.0625);
  CHECK(j["comparisons"][1]["a_better"] == false);
  CHECK(j["comparisons"][0]["bootstrap"].is_null());
}

TEST_CASE("report rules: the bootstrap column where the folds kept per-frame counts", "[eval][report][statistics]") {
  auto make = [](const std::string& name, double error, uint64_t seed) {
    ModelResult m;
    m.name = name;
    for (int k = 0; k < 3; ++k) {
      FoldResult f;
      f.fold = k;
      f.frames = model_frames(30, error + 0.002 * k, seed + static_cast<uint64_t>(k));
      RoadHistogram pooled;
      for (const auto& fr : f.frames) pooled += fr.histogram;
      f.perspective["all"] = metrics_from_histogram(pooled);
      m.folds.push_back(f);
    }
    return m;
  };
  const std::vector<ModelResult> models = {make("better", 0.03, 10), make("worse", 0.09, 20)};
  ComparisonOptions options;
  options.bootstrap_options.resamples = 1000;
  const auto pairs = compare_models(models, options);
  REQUIRE(pairs.size() == 1);
  REQUIRE(pairs[0].bootstrap);
  CHECK(pairs[0].bootstrap->frames == 30);
  CHECK(pairs[0].bootstrap->excludes_zero());
  // The observed value is the MaxF of the counts pooled over frames and folds.
  RoadHistogram a, b;
  for (const auto& f : models[0].folds)
    for (const auto& fr : f.frames) a += fr.histogram;
  for (const auto& f : models[1].folds)
    for (const auto& fr : f.frames) b += fr.histogram;
  CHECK(pairs[0].bootstrap->observed == metrics_from_histogram(a).maxf - metrics_from_histogram(b).maxf);
  // A model whose folds were tested on other frames is refused.
  auto other = models;
  other[1].folds[2].frames[0].frame = "elsewhere";
  CHECK_THROWS_WITH(compare_models(other, options), Catch::Contains("worse"));
}

TEST_CASE("report rules: with one fold the bootstrap over test frames decides 'better'", "[eval][report][statistics]") {
  auto make = [](const std::string& name, double error, uint64_t seed) {
    ModelResult m;
    m.name = name;
    FoldResult f;
    f.frames = model_frames(40, error, seed);
    RoadHistogram pooled;
    for (const auto& fr : f.frames) pooled += fr.histogram;
    f.perspective["all"] = metrics_from_histogram(pooled);
    m.folds.push_back(f);
    return m;
  };
  ComparisonOptions options;
  options.bootstrap_options.resamples = 1000;
  // Clearly apart on these frames: the fold interval does not exist, the bootstrap's is above 0.
  const std::vector<ModelResult> apart = {make("worse", 0.09, 20), make("better", 0.03, 10)};
  auto pairs = compare_models(apart, options);
  REQUIRE(pairs.size() == 1);
  CHECK_FALSE(pairs[0].difference.ci_low);
  REQUIRE(pairs[0].bootstrap);
  REQUIRE(pairs[0].bootstrap->ci_low > 0);
  CHECK(pairs[0].a == 1);
  CHECK(pairs[0].a_better());
  CHECK(std::string(pairs[0].better_by()) == "bootstrap");
  // Nearly the same model: the bootstrap interval holds 0, so no verdict.
  const std::vector<ModelResult> close = {make("one", 0.05, 30), make("two", 0.05, 31)};
  pairs = compare_models(close, options);
  REQUIRE(pairs[0].bootstrap);
  CHECK(pairs[0].bootstrap->ci_low <= 0);
  CHECK_FALSE(pairs[0].a_better());
  // Without per-frame counts one fold has neither interval.
  std::vector<ModelResult> bare = apart;
  for (auto& m : bare) m.folds[0].frames.clear();
  pairs = compare_models(bare, options);
  CHECK_FALSE(pairs[0].bootstrap);
  CHECK_FALSE(pairs[0].a_better());
  CHECK(std::string(pairs[0].better_by()) == "none");
  // The report says what decided: the JSON's better_by and the markdown's verdict.
  ReportOptions report;
  report.bootstrap_resamples = 1000;
  const nlohmann::json j = report_json(apart, report);
  CHECK(j["comparisons"][0]["better_by"] == "bootstrap");
  CHECK(j["comparisons"][0]["a_better"] == true);
  CHECK(report_markdown(apart, report).find("- better: better than worse") != std::string::npos);
}

TEST_CASE("report.tex: booktabs, mean +- std, best in bold, degenerate marked", "[eval][report]") {
  const RoadMetrics good1 = scored(0.950, 0.960, 0.9550, 300, 700);
  RoadMetrics good2 = scored(0.940, 0.950, 0.9450, 300, 700);
  RoadMetrics all_road = scored(0.30, 1.0, 0.9990, 300, 700);
  all_road.fn = all_road.tn = 0;
  std::vector<ModelResult> models = {model("early_rgb", {good1, good1}), model("late", {good2, scored(0.94, 0.95, 0.9350, 300, 700)}),
                                     model("collapsed", {all_road, all_road})};
  ModelResult failed;
  failed.name = "broken";
  failed.error = "NaN loss";
  models.push_back(failed);
  ReportOptions options;
  options.title = "Ablation & co";
  options.bootstrap_resamples = 0;
  const std::string tex = report_tex(models, options);
  INFO(tex);
  CHECK(tex.find("\\usepackage{booktabs}") != std::string::npos);
  CHECK(tex.find("\\caption{Ablation \\& co: all, perspective view, mean $\\pm$ std over folds (\\%)}") != std::string::npos);
  CHECK(tex.find("\\toprule\nModel & PRE & REC & MaxF & AP & IoU & Folds \\\\\n\\midrule\n") != std::string::npos);
  CHECK(tex.find("early\\_rgb & \\textbf{95.00} $\\pm$ 0.00 & \\textbf{96.00} $\\pm$ 0.00 & \\textbf{95.50} $\\pm$ 0.00") !=
        std::string::npos);
  CHECK(tex.find("late & 94.00 $\\pm$ 0.00 & 95.00 $\\pm$ 0.00 & 94.00 $\\pm$ 0.71") != std::string::npos);
  CHECK(tex.find("collapsed$^\\dag$ & 30.00 $\\pm$ 0.00 & 100.00") != std::string::npos);
  CHECK(tex.find("broken & \\multicolumn{5}{c}{failed} & 0 \\\\") != std::string::npos);
  CHECK(tex.find("\\bottomrule\n\\end{tabular}") != std::string::npos);
  // One model: no bold.
  CHECK(report_tex({models[0]}, options).find("\\textbf") == std::string::npos);
}
