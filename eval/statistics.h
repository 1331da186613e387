#pragma once
// Which differences between two models are real: statistics of paired samples.
//
// Two kinds of pairing:
// - across folds: model A's and model B's test MaxF of the same fold (same training folds, same
//   test frames) form one pair; mean difference with its Student-t interval, paired t-test,
//   Wilcoxon signed-rank test (paired_difference, paired_t_test, wilcoxon_signed_rank);
// - across test frames: each frame's pixel counts per threshold of A and of B move together in
//   a bootstrap resample of the frames; the pooled MaxF of the resample is computed from the
//   summed counts exactly as the report's MaxF (metrics_from_histogram), so the observed
//   difference of a single fold is the difference of the two folds' reported MaxF
//   (paired_bootstrap_maxf).
// Differences are always A - B. docs/STATISTICS.md has the formulas and what five folds can
// and cannot tell.
//
// The two-sided p-values are those of SciPy 1.10 (Debian 12), checked against committed
// fixtures (tests/data/stats/, scripts/make_stats_fixtures.py):
// - paired_t_test = scipy.stats.ttest_rel(a, b): t = mean(d) / (sd(d) / sqrt(n)), sd with n - 1,
//   p = 2 * sf_t(|t|, n - 1). When every difference is the same nonzero value (sd 0), t is
//   +-inf and p = 0, as SciPy; when every difference is 0, t and p are undefined (SciPy: nan).
// - wilcoxon_signed_rank = scipy.stats.wilcoxon(a, b) with its defaults (zero_method "wilcox",
//   correction False, method "auto"). With n <= 50 pairs and no zero difference the exact null
//   distribution of r_plus (the rank sum of the positive differences) is used:
//   p = min(1, 2 * min(P(R <= r_plus), P(R >= r_plus))), and p = 1 at the centre. Tied |d| get
//   their average rank; SciPy 1.10 then still uses the exact distribution with r_plus truncated
//   to an integer, and so do we (the p-value is then only approximate). With a zero difference,
//   or more than 50 pairs, the zeros are dropped and the normal approximation is used:
//   z = (T - m(m+1)/4) / sqrt((m(m+1)(2m+1) - sum_ties t(t^2-1)/2) / 24), m the nonzero count,
//   p = 2 * sf_normal(|z|), without continuity correction. When every difference is 0 the test
//   is undefined (SciPy raises). The statistic is T = min(r_plus, r_minus).
//   The smallest attainable exact p with n pairs is 2 / 2^n: 0.0625 for n = 5.
//
// Inputs with a non-finite value, or two samples of different lengths, are errors
// (std::invalid_argument naming what was wrong).
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "eval/metrics.h"

namespace roadfuse::eval {

// --- distributions (double precision; tests check them against SciPy to 1e-10 or better) ---

// The regularized incomplete beta function I_x(a, b), a, b > 0, x in [0, 1] (continued fraction).
double regularized_incomplete_beta(double a, double b, double x);
// Student's t with `dof` > 0 degrees of freedom: cdf P(T <= t), survival P(T > t).
double student_t_cdf(double t, double dof);
double student_t_sf(double t, double dof);
// The quantile: the t with student_t_cdf(t, dof) = p, p in (0, 1) (scipy.stats.t.ppf). Found by
// safeguarded Newton steps on log tail probabilities; relative accuracy about 1e-14.
double student_t_quantile(double p, double dof);
// Standard normal survival function P(Z > z).
double normal_sf(double z);

// --- across folds ---

// The mean of d = a - b and its two-sided Student-t interval mean +- t_{(1+c)/2, n-1} sd / sqrt(n).
// The interval needs n >= 2; with sd 0 it is the point [mean, mean].
struct PairedDifference {
  int n = 0;
  double mean = 0;
  std::optional<double> sd;                   // sample standard deviation of d (n - 1), n >= 2
  std::optional<double> ci_low, ci_high;      // n >= 2
  double confidence = 0.95;
  // The interval lies wholly above or below 0 (never true without an interval).
  bool excludes_zero() const { return ci_low && ci_high && (*ci_low > 0 || *ci_high < 0); }
};
PairedDifference paired_difference(const std::vector<double>& a, const std::vector<double>& b,
                                   double confidence = 0.95);

struct TestResult {
  int n = 0;                         // pairs given
  std::optional<double> statistic;   // t for the t-test, T = min(r_plus, r_minus) for Wilcoxon
  std::optional<double> p_value;     // two-sided; empty when undefined (see above)
  bool exact = false;                // Wilcoxon: exact distribution (else normal approximation)
  std::string note;                  // why p is undefined or approximate, "" otherwise
};
// Both need n >= 2 (else p is undefined, with a note).
TestResult paired_t_test(const std::vector<double>& a, const std::vector<double>& b);
TestResult wilcoxon_signed_rank(const std::vector<double>& a, const std::vector<double>& b);

// P(r_plus = r) for r = 0 .. n(n+1)/2 when none of n differences is zero or tied.
std::vector<double> wilcoxon_null_distribution(int n);

// Average ranks (1-based) of the values, ties sharing the mean of their positions (as
// scipy.stats.rankdata's default).
std::vector<double> average_ranks(const std::vector<double>& values);

// Quantile of sorted values by linear interpolation between order statistics (numpy's default
// percentile): position q * (size - 1). q in [0, 1], values non-empty and sorted ascending.
double sorted_quantile(const std::vector<double>& sorted, double q);

// --- across test frames ---

struct BootstrapOptions {
  int resamples = 10000;
  uint64_t seed = 0;          // nn::Rng seed
  double confidence = 0.95;   // percentile interval [(1-c)/2, (1+c)/2]
};

// Which frames each resample draws, so that every model is resampled the same way: resample r
// holds, for each of the `frames` frames, how many times it was drawn (the draws are
// nn::Rng(seed).below(frames), frames x resamples of them, resample after resample).
struct BootstrapPlan {
  int64_t frames = 0;
  int resamples = 0;
  uint64_t seed = 0;
  std::vector<uint32_t> multiplicity;  // resamples x frames, row-major
};
BootstrapPlan make_bootstrap_plan(int64_t frames, int resamples, uint64_t seed);

// The pooled MaxF of each resample of `frames` (one histogram per frame, in the plan's frame
// order): metrics_from_histogram(sum of multiplicity x histogram).maxf. Parallel over resamples
// (nn threads); the values do not depend on the thread count.
std::vector<double> bootstrap_pooled_maxf(const std::vector<RoadHistogram>& frames,
                                          const BootstrapPlan& plan);

struct BootstrapResult {
  double observed = 0;          // MaxF(pooled A) - MaxF(pooled B) on all frames once
  double ci_low = 0, ci_high = 0;  // percentile interval of the resampled differences
  double share_at_or_below_zero = 0;  // share of resamples with difference <= 0
  int resamples = 0;
  int64_t frames = 0;
  double confidence = 0.95;
  bool excludes_zero() const { return ci_low > 0 || ci_high < 0; }
};
// From the two models' replicate MaxF of one plan (same length) and the observed difference.
BootstrapResult summarize_bootstrap(double observed, const std::vector<double>& maxf_a,
                                    const std::vector<double>& maxf_b, double confidence = 0.95);

// One test frame's counts per probability byte, as scoring accumulates them (eval/per_frame.h
// writes and reads them). `frame` is the frame id, the key that pairs two models' frames.
struct FrameHistogram {
  std::string frame;
  std::string category;
  RoadHistogram histogram;
};

// The paired bootstrap of MaxF(A) - MaxF(B) over the test frames. The two lists must hold the
// same frames (in any order; they are paired by id) with the same ground truth (equal positives
// and negatives per frame), else std::invalid_argument naming the first frame that differs.
// A frame listed twice in one model is an error.
BootstrapResult paired_bootstrap_maxf(const std::vector<FrameHistogram>& a,
                                      const std::vector<FrameHistogram>& b,
                                      const BootstrapOptions& options = {});

// Pairs two models' frames by id (sorted by id) into parallel histogram lists, with the checks
// of paired_bootstrap_maxf; `what_a`, `what_b` name the models in errors.
void pair_frames(const std::vector<FrameHistogram>& a, const std::vector<FrameHistogram>& b,
                 std::vector<RoadHistogram>& paired_a, std::vector<RoadHistogram>& paired_b,
                 const std::string& what_a = "A", const std::string& what_b = "B");

}  // namespace roadfuse::eval
