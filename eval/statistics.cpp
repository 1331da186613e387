#include "eval/statistics.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numbers>
#include <stdexcept>

#include "nn/rng.h"
#include "nn/threads.h"

namespace roadfuse::eval {

namespace {

void check_pairs(const std::vector<double>& a, const std::vector<double>& b, const char* what) {
  if (a.size() != b.size())
    throw std::invalid_argument(std::string(what) + ": the samples have different lengths (" +
                                std::to_string(a.size()) + " and " + std::to_string(b.size()) + ")");
  for (std::size_t i = 0; i < a.size(); ++i)
    if (!std::isfinite(a[i]) || !std::isfinite(b[i]))
      throw std::invalid_argument(std::string(what) + ": pair " + std::to_string(i) +
                                  " has a non-finite value");
}

std::vector<double> differences(const std::vector<double>& a, const std::vector<double>& b) {
  std::vector<double> d(a.size());
  for (std::size_t i = 0; i < a.size(); ++i) d[i] = a[i] - b[i];
  return d;
}

// numpy's float64 add.reduce (pairwise summation with 8 accumulators below 128 values), so that
// a mean and a variance round as SciPy's do, e.g. to exactly 0 for equal differences.
double numpy_sum(const double* a, std::size_t n) {
  if (n < 8) {
    double res = 0.0;
    for (std::size_t i = 0; i < n; ++i) res += a[i];
    return res;
  }
  if (n <= 128) {
    double r[8];
    for (int j = 0; j < 8; ++j) r[j] = a[j];
    std::size_t i = 8;
    for (; i < n - n % 8; i += 8)
      for (int j = 0; j < 8; ++j) r[j] += a[i + j];
    double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
    for (; i < n; ++i) res += a[i];
    return res;
  }
  std::size_t n2 = n / 2;
  n2 -= n2 % 8;
  return numpy_sum(a, n2) + numpy_sum(a + n2, n - n2);
}

double numpy_mean(const std::vector<double>& v) {
  return numpy_sum(v.data(), v.size()) / static_cast<double>(v.size());
}

// Sample variance (ddof 1) as numpy's var: mean first, then the sum of squared deviations.
double numpy_sample_variance(const std::vector<double>& v) {
  const double mean = numpy_mean(v);
  std::vector<double> squares(v.size());
  for (std::size_t i = 0; i < v.size(); ++i) squares[i] = (v[i] - mean) * (v[i] - mean);
  return numpy_sum(squares.data(), squares.size()) / static_cast<double>(v.size() - 1);
}

// I_x(a, b) by the continued fraction (modified Lentz), given x and y = 1 - x separately so
// that tails keep their relative precision. Needs x < (a + 1) / (a + b + 2) to converge fast.
double beta_continued_fraction(double a, double b, double x, double y) {
  const double tiny = 1e-300;
  const double log_front =
      a * std::log(x) + b * std::log(y) - (std::lgamma(a) + std::lgamma(b) - std::lgamma(a + b));
  double c = 1.0;
  double d = 1.0 - (a + b) * x / (a + 1.0);
  if (std::fabs(d) < tiny) d = tiny;
  d = 1.0 / d;
  double h = d;
  for (int m = 1; m <= 10000; ++m) {
    const double md = static_cast<double>(m);
    // Even step: d_{2m} = m (b - m) x / ((a + 2m - 1)(a + 2m)).
    double coefficient = md * (b - md) * x / ((a + 2 * md - 1) * (a + 2 * md));
    d = 1.0 + coefficient * d;
    if (std::fabs(d) < tiny) d = tiny;
    c = 1.0 + coefficient / c;
    if (std::fabs(c) < tiny) c = tiny;
    d = 1.0 / d;
    h *= d * c;
    // Odd step: d_{2m+1} = -(a + m)(a + b + m) x / ((a + 2m)(a + 2m + 1)).
    coefficient = -(a + md) * (a + b + md) * x / ((a + 2 * md) * (a + 2 * md + 1));
    d = 1.0 + coefficient * d;
    if (std::fabs(d) < tiny) d = tiny;
    c = 1.0 + coefficient / c;
    if (std::fabs(c) < tiny) c = tiny;
    d = 1.0 / d;
    const double delta = d * c;
    h *= delta;
    if (std::fabs(delta - 1.0) < 1e-16) break;
  }
  return std::exp(log_front) * h / a;
}

double incomplete_beta(double a, double b, double x, double y) {
  if (x <= 0) return 0.0;
  if (y <= 0) return 1.0;
  if (x < (a + 1.0) / (a + b + 2.0)) return beta_continued_fraction(a, b, x, y);
  return 1.0 - beta_continued_fraction(b, a, y, x);
}

// P(T > t) for t >= 0, from the incomplete beta at x = dof / (dof + t^2) (tail = I_x / 2).
double t_upper_tail(double t, double dof) {
  if (std::isinf(t)) return 0.0;
  const double t2 = t * t;
  const double x = dof / (dof + t2);
  const double y = t2 / (dof + t2);
  return 0.5 * incomplete_beta(0.5 * dof, 0.5, x, y);
}

double t_density(double t, double dof) {
  return std::exp(std::lgamma(0.5 * (dof + 1)) - std::lgamma(0.5 * dof) -
                  0.5 * std::log(dof * std::numbers::pi) - 0.5 * (dof + 1) * std::log1p(t * t / dof));
}

void check_dof(double dof, const char* what) {
  if (!(dof > 0) || !std::isfinite(dof))
    throw std::invalid_argument(std::string(what) + ": degrees of freedom must be positive and finite, got " +
                                std::to_string(dof));
}

}  // namespace

double regularized_incomplete_beta(double a, double b, double x) {
  if (!(a > 0) || !(b > 0) || !std::isfinite(a) || !std::isfinite(b))
    throw std::invalid_argument("regularized_incomplete_beta: a and b must be positive and finite");
  if (!(x >= 0 && x <= 1))
    throw std::invalid_argument("regularized_incomplete_beta: x must be in [0, 1], got " + std::to_string(x));
  return incomplete_beta(a, b, x, 1.0 - x);
}

double student_t_sf(double t, double dof) {
  check_dof(dof, "student_t_sf");
  if (std::isnan(t)) throw std::invalid_argument("student_t_sf: t is NaN");
  return t >= 0 ? t_upper_tail(t, dof) : 1.0 - t_upper_tail(-t, dof);
}

double student_t_cdf(double t, double dof) {
  check_dof(dof, "student_t_cdf");
  if (std::isnan(t)) throw std::invalid_argument("student_t_cdf: t is NaN");
  return t <= 0 ? t_upper_tail(-t, dof) : 1.0 - t_upper_tail(t, dof);
}

double student_t_quantile(double p, double dof) {
  check_dof(dof, "student_t_quantile");
  if (!(p > 0 && p < 1))
    throw std::invalid_argument("student_t_quantile: p must be in (0, 1), got " + std::to_string(p));
  if (p == 0.5) return 0.0;
  // Solve P(T > t) = q for t > 0 on the smaller tail (1 - p is exact for p >= 0.5).
  const double q = p < 0.5 ? p : 1.0 - p;
  double lo = 0.0, hi = 1.0;
  while (t_upper_tail(hi, dof) > q && hi < 1e300) {
    lo = hi;
    hi *= 2.0;
  }
  const double log_q = std::log(q);
  double t = 0.5 * (lo + hi);
  for (int iteration = 0; iteration < 400; ++iteration) {
    const double tail = t_upper_tail(t, dof);
    if (tail > q) lo = t;
    else hi = t;
    // Newton on log tail(t) - log q, whose derivative is -density / tail.
    const double step = (std::log(tail) - log_q) * tail / t_density(t, dof);
    double next = t + step;
    if (!(next > lo && next < hi) || !std::isfinite(next)) next = 0.5 * (lo + hi);
    const bool converged = std::fabs(next - t) <= 1e-15 * std::fabs(next) || hi - lo <= 1e-15 * hi;
    t = next;
    if (converged) break;
  }
  return p < 0.5 ? -t : t;
}

double normal_sf(double z) { return 0.5 * std::erfc(z / std::numbers::sqrt2); }

PairedDifference paired_difference(const std::vector<double>& a, const std::vector<double>& b,
                                   double confidence) {
  check_pairs(a, b, "paired_difference");
  if (!(confidence > 0 && confidence < 1))
    throw std::invalid_argument("paired_difference: confidence must be in (0, 1)");
  PairedDifference r;
  r.n = static_cast<int>(a.size());
  r.confidence = confidence;
  if (a.empty()) return r;
  const std::vector<double> d = differences(a, b);
  r.mean = numpy_mean(d);
  if (r.n < 2) return r;
  r.sd = std::sqrt(numpy_sample_variance(d));
  const double half = student_t_quantile(0.5 * (1 + confidence), r.n - 1) * *r.sd / std::sqrt(r.n);
  r.ci_low = r.mean - half;
  r.ci_high = r.mean + half;
  return r;
}

TestResult paired_t_test(const std::vector<double>& a, const std::vector<double>& b) {
  check_pairs(a, b, "paired_t_test");
  TestResult r;
  r.n = static_cast<int>(a.size());
  r.exact = true;
  if (r.n < 2) {
    r.note = "fewer than 2 pairs";
    return r;
  }
  const std::vector<double> d = differences(a, b);
  const double mean = numpy_mean(d);
  const double se = std::sqrt(numpy_sample_variance(d) / r.n);
  if (se == 0) {
    if (mean == 0) {
      r.note = "every difference is 0";
      return r;
    }
    r.statistic = mean > 0 ? std::numeric_limits<double>::infinity()
                           : -std::numeric_limits<double>::infinity();
    r.p_value = 0.0;
    r.note = "every difference is the same";
    return r;
  }
  const double t = mean / se;
  r.statistic = t;
  r.p_value = std::min(1.0, 2.0 * t_upper_tail(std::fabs(t), r.n - 1));
  return r;
}

std::vector<double> wilcoxon_null_distribution(int n) {
  if (n < 0) throw std::invalid_argument("wilcoxon_null_distribution: n must be >= 0");
  // Adding rank k: r_plus keeps its value (k negative) or grows by k, each with probability 1/2.
  std::vector<double> c{1.0};
  for (int k = 1; k <= n; ++k) {
    std::vector<double> next(static_cast<std::size_t>(k * (k + 1) / 2 + 1), 0.0);
    const std::size_t m = c.size();
    for (std::size_t i = 0; i < m; ++i) next[i] = c[i] * 0.5;
    for (std::size_t i = 0; i < m; ++i) next[next.size() - m + i] += c[i] * 0.5;
    c = std::move(next);
  }
  return c;
}

std::vector<double> average_ranks(const std::vector<double>& values) {
  std::vector<std::size_t> order(values.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t x, std::size_t y) { return values[x] < values[y]; });
  std::vector<double> ranks(values.size());
  for (std::size_t begin = 0; begin < order.size();) {
    std::size_t end = begin + 1;
    while (end < order.size() && values[order[end]] == values[order[begin]]) ++end;
    // Positions begin+1 .. end share their mean rank.
    const double rank = 0.5 * static_cast<double>(begin + 1 + end);
    for (std::size_t i = begin; i < end; ++i) ranks[order[i]] = rank;
    begin = end;
  }
  return ranks;
}

TestResult wilcoxon_signed_rank(const std::vector<double>& a, const std::vector<double>& b) {
  check_pairs(a, b, "wilcoxon_signed_rank");
  TestResult r;
  r.n = static_cast<int>(a.size());
  if (r.n < 2) {
    r.note = "fewer than 2 pairs";
    return r;
  }
  std::vector<double> d = differences(a, b);
  const auto zeros = std::count(d.begin(), d.end(), 0.0);
  if (zeros == static_cast<long>(d.size())) {
    r.note = "every difference is 0";
    return r;
  }
  r.exact = d.size() <= 50 && zeros == 0;
  if (!r.exact) d.erase(std::remove(d.begin(), d.end(), 0.0), d.end());
  std::vector<double> magnitude(d.size());
  for (std::size_t i = 0; i < d.size(); ++i) magnitude[i] = std::fabs(d[i]);
  const std::vector<double> ranks = average_ranks(magnitude);
  double r_plus = 0, r_minus = 0;
  for (std::size_t i = 0; i < d.size(); ++i) {
    if (d[i] > 0) r_plus += ranks[i];
    else r_minus += ranks[i];
  }
  r.statistic = std::min(r_plus, r_minus);
  std::map<double, int> tie_sizes;
  for (double rank : ranks) ++tie_sizes[rank];
  const bool ties = std::any_of(tie_sizes.begin(), tie_sizes.end(), [](const auto& t) { return t.second > 1; });
  const double count = static_cast<double>(d.size());
  if (r.exact) {
    const std::vector<double> pmf = wilcoxon_null_distribution(static_cast<int>(d.size()));
    const std::size_t k = static_cast<std::size_t>(r_plus);  // truncated when ranks tie, as SciPy 1.10
    if (k == (pmf.size() - 1) / 2) {
      r.p_value = 1.0;
    } else {
      const double p_less = numpy_sum(pmf.data(), k + 1);
      const double p_greater = numpy_sum(pmf.data() + k, pmf.size() - k);
      r.p_value = std::clamp(2.0 * std::min(p_less, p_greater), 0.0, 1.0);
    }
    if (ties) r.note = "tied differences: exact distribution with r_plus truncated (as SciPy 1.10)";
    return r;
  }
  const double mean = count * (count + 1) * 0.25;
  double variance = count * (count + 1) * (2 * count + 1);
  for (const auto& [rank, size] : tie_sizes)
    if (size > 1) variance -= 0.5 * size * (static_cast<double>(size) * size - 1);
  const double z = (*r.statistic - mean) / std::sqrt(variance / 24);
  r.p_value = 2.0 * normal_sf(std::fabs(z));
  r.note = zeros > 0 ? "zero differences dropped: normal approximation"
                     : "more than 50 pairs: normal approximation";
  return r;
}

double sorted_quantile(const std::vector<double>& sorted, double q) {
  if (sorted.empty()) throw std::invalid_argument("sorted_quantile: no values");
  if (!(q >= 0 && q <= 1)) throw std::invalid_argument("sorted_quantile: q must be in [0, 1]");
  const double position = q * static_cast<double>(sorted.size() - 1);
  const std::size_t below = static_cast<std::size_t>(std::floor(position));
  const std::size_t above = std::min(below + 1, sorted.size() - 1);
  const double fraction = position - static_cast<double>(below);
  return sorted[below] + fraction * (sorted[above] - sorted[below]);
}

BootstrapPlan make_bootstrap_plan(int64_t frames, int resamples, uint64_t seed) {
  if (frames < 1) throw std::invalid_argument("bootstrap: no frames to resample");
  if (frames > std::numeric_limits<uint32_t>::max())
    throw std::invalid_argument("bootstrap: too many frames");
  if (resamples < 1) throw std::invalid_argument("bootstrap: resamples must be >= 1");
  BootstrapPlan plan;
  plan.frames = frames;
  plan.resamples = resamples;
  plan.seed = seed;
  plan.multiplicity.assign(static_cast<std::size_t>(frames) * static_cast<std::size_t>(resamples), 0);
  nn::Rng rng(seed);
  for (int r = 0; r < resamples; ++r) {
    uint32_t* row = plan.multiplicity.data() + static_cast<std::size_t>(r) * static_cast<std::size_t>(frames);
    for (int64_t i = 0; i < frames; ++i) ++row[rng.below(static_cast<uint32_t>(frames))];
  }
  return plan;
}

std::vector<double> bootstrap_pooled_maxf(const std::vector<RoadHistogram>& frames,
                                          const BootstrapPlan& plan) {
  if (static_cast<int64_t>(frames.size()) != plan.frames)
    throw std::invalid_argument("bootstrap: " + std::to_string(frames.size()) +
                                " frames given for a plan of " + std::to_string(plan.frames));
  std::vector<double> maxf(static_cast<std::size_t>(plan.resamples));
  const std::size_t n = frames.size();
#pragma omp parallel for schedule(static) num_threads(nn::num_threads())
  for (int r = 0; r < plan.resamples; ++r) {
    const uint32_t* row = plan.multiplicity.data() + static_cast<std::size_t>(r) * n;
    RoadHistogram pooled;
    for (std::size_t i = 0; i < n; ++i) {
      const int64_t w = row[i];
      if (w == 0) continue;
      for (int k = 0; k < kThresholdCount; ++k) {
        pooled.road[k] += w * frames[i].road[k];
        pooled.non_road[k] += w * frames[i].non_road[k];
      }
    }
    maxf[static_cast<std::size_t>(r)] = metrics_from_histogram(pooled).maxf;
  }
  return maxf;
}

BootstrapResult summarize_bootstrap(double observed, const std::vector<double>& maxf_a,
                                    const std::vector<double>& maxf_b, double confidence) {
  if (maxf_a.size() != maxf_b.size() || maxf_a.empty())
    throw std::invalid_argument("bootstrap: the two models need the same, nonzero number of resamples");
  if (!(confidence > 0 && confidence < 1))
    throw std::invalid_argument("bootstrap: confidence must be in (0, 1)");
  std::vector<double> d(maxf_a.size());
  std::size_t at_or_below = 0;
  for (std::size_t r = 0; r < d.size(); ++r) {
    d[r] = maxf_a[r] - maxf_b[r];
    if (d[r] <= 0) ++at_or_below;
  }
  std::sort(d.begin(), d.end());
  BootstrapResult result;
  result.observed = observed;
  result.ci_low = sorted_quantile(d, 0.5 * (1 - confidence));
  result.ci_high = sorted_quantile(d, 0.5 * (1 + confidence));
  result.share_at_or_below_zero = static_cast<double>(at_or_below) / static_cast<double>(d.size());
  result.resamples = static_cast<int>(d.size());
  result.confidence = confidence;
  return result;
}

void pair_frames(const std::vector<FrameHistogram>& a, const std::vector<FrameHistogram>& b,
                 std::vector<RoadHistogram>& paired_a, std::vector<RoadHistogram>& paired_b,
                 const std::string& what_a, const std::string& what_b) {
  auto index = [](const std::vector<FrameHistogram>& frames, const std::string& what) {
    std::map<std::string, const FrameHistogram*> by_id;
    for (const FrameHistogram& f : frames)
      if (!by_id.emplace(f.frame, &f).second)
        throw std::invalid_argument(what + ": frame '" + f.frame + "' is listed twice");
    return by_id;
  };
  const auto ia = index(a, what_a);
  const auto ib = index(b, what_b);
  paired_a.clear();
  paired_b.clear();
  for (const auto& [id, fa] : ia) {
    auto it = ib.find(id);
    if (it == ib.end())
      throw std::invalid_argument("test frame '" + id + "' is scored for " + what_a + " but not for " + what_b +
                                  ": the models were not tested on the same frames");
    const RoadHistogram& ha = fa->histogram;
    const RoadHistogram& hb = it->second->histogram;
    if (ha.positives() != hb.positives() || ha.negatives() != hb.negatives())
      throw std::invalid_argument("test frame '" + id + "' has another ground truth for " + what_a + " (" +
                                  std::to_string(ha.positives()) + " road, " + std::to_string(ha.negatives()) +
                                  " non-road pixels) than for " + what_b + " (" + std::to_string(hb.positives()) +
                                  ", " + std::to_string(hb.negatives()) + ")");
    paired_a.push_back(ha);
    paired_b.push_back(hb);
  }
  for (const auto& [id, fb] : ib)
    if (!ia.count(id))
      throw std::invalid_argument("test frame '" + id + "' is scored for " + what_b + " but not for " + what_a +
                                  ": the models were not tested on the same frames");
}

BootstrapResult paired_bootstrap_maxf(const std::vector<FrameHistogram>& a,
                                      const std::vector<FrameHistogram>& b,
                                      const BootstrapOptions& options) {
  std::vector<RoadHistogram> ha, hb;
  pair_frames(a, b, ha, hb);
  RoadHistogram pooled_a, pooled_b;
  for (std::size_t i = 0; i < ha.size(); ++i) {
    pooled_a += ha[i];
    pooled_b += hb[i];
  }
  const double observed = metrics_from_histogram(pooled_a).maxf - metrics_from_histogram(pooled_b).maxf;
  const BootstrapPlan plan = make_bootstrap_plan(static_cast<int64_t>(ha.size()), options.resamples, options.seed);
  BootstrapResult result = summarize_bootstrap(observed, bootstrap_pooled_maxf(ha, plan),
                                               bootstrap_pooled_maxf(hb, plan), options.confidence);
  result.frames = static_cast<int64_t>(ha.size());
  return result;
}

}  // namespace roadfuse::eval
