#include "eval/comparison.h"

#include <map>
#include <stdexcept>

#include "eval/per_frame.h"

namespace roadfuse::eval {

std::map<int, double> fold_values(const ModelResult& model, const std::string& view,
                                  const std::string& category, Metric metric) {
  std::map<int, double> values;
  for (const FoldResult& f : model.folds) {
    const auto& by_cat = view == "bev" ? f.bev : f.perspective;
    auto it = by_cat.find(category);
    if (it != by_cat.end()) values[f.fold] = metric_value(it->second, metric);
  }
  return values;
}

namespace {

// A model's test frames over a set of folds, summed per frame and resampled with the shared
// plan; computed once per (model, folds), as most pairs share all folds.
struct Replicates {
  std::vector<FrameHistogram> frames;  // summed over the folds, sorted by id
  std::vector<double> maxf;            // per resample
  double observed = 0;
};

class BootstrapCache {
 public:
  BootstrapCache(const std::vector<ModelResult>& models, const BootstrapOptions& options, std::string category)
      : models_(models), options_(options), category_(std::move(category)) {}

  // Null when one of the folds has no frames.
  const Replicates* get(std::size_t model, const std::vector<int>& folds) {
    const auto key = std::make_pair(model, folds);
    auto it = cache_.find(key);
    if (it != cache_.end()) return it->second ? &*it->second : nullptr;
    std::optional<Replicates>& slot = cache_[key];
    std::vector<std::vector<FrameHistogram>> per_fold;
    for (int k : folds)
      for (const FoldResult& f : models_[model].folds) {
        if (f.fold != k) continue;
        if (f.frames.empty()) return nullptr;
        std::vector<FrameHistogram> kept;
        for (const FrameHistogram& h : f.frames)
          if (category_ == RoadEvaluator::kAll || h.category == category_) kept.push_back(h);
        per_fold.push_back(std::move(kept));
      }
    if (per_fold.size() != folds.size() || per_fold.front().empty()) return nullptr;
    Replicates r;
    r.frames = sum_over_folds(per_fold, models_[model].name);
    const int64_t n = static_cast<int64_t>(r.frames.size());
    auto plan = plans_.find(n);
    if (plan == plans_.end())
      plan = plans_.emplace(n, make_bootstrap_plan(n, options_.resamples, options_.seed)).first;
    std::vector<RoadHistogram> histograms;
    RoadHistogram pooled;
    for (const FrameHistogram& f : r.frames) {
      histograms.push_back(f.histogram);
      pooled += f.histogram;
    }
    r.maxf = bootstrap_pooled_maxf(histograms, plan->second);
    r.observed = metrics_from_histogram(pooled).maxf;
    slot = std::move(r);
    return &*slot;
  }

 private:
  const std::vector<ModelResult>& models_;
  BootstrapOptions options_;
  std::string category_;
  std::map<std::pair<std::size_t, std::vector<int>>, std::optional<Replicates>> cache_;
  std::map<int64_t, BootstrapPlan> plans_;  // one per frame count: the same resamples for every model
};

}  // namespace

std::vector<PairComparison> compare_models(const std::vector<ModelResult>& models,
                                           const ComparisonOptions& options) {
  std::vector<std::map<int, double>> values(models.size());
  for (std::size_t i = 0; i < models.size(); ++i)
    if (models[i].error.empty())
      values[i] = fold_values(models[i], options.view, options.category, options.metric);
  BootstrapCache cache(models, options.bootstrap_options, options.category);
  std::vector<PairComparison> out;
  for (std::size_t i = 0; i < models.size(); ++i) {
    for (std::size_t j = i + 1; j < models.size(); ++j) {
      if (values[i].empty() || values[j].empty()) continue;
      std::vector<int> folds;
      std::vector<double> vi, vj;
      for (const auto& [k, v] : values[i]) {
        auto it = values[j].find(k);
        if (it == values[j].end()) continue;
        folds.push_back(k);
        vi.push_back(v);
        vj.push_back(it->second);
      }
      if (folds.empty()) continue;
      double mean_i = 0, mean_j = 0;
      for (std::size_t k = 0; k < vi.size(); ++k) {
        mean_i += vi[k];
        mean_j += vj[k];
      }
      PairComparison c;
      const bool swap = mean_j > mean_i;
      c.a = swap ? j : i;
      c.b = swap ? i : j;
      const std::vector<double>& va = swap ? vj : vi;
      const std::vector<double>& vb = swap ? vi : vj;
      c.folds = folds;
      c.difference = paired_difference(va, vb);
      c.t_test = paired_t_test(va, vb);
      c.wilcoxon = wilcoxon_signed_rank(va, vb);
      if (options.bootstrap && options.view == "perspective") {
        const Replicates* ra = cache.get(c.a, folds);
        const Replicates* rb = ra ? cache.get(c.b, folds) : nullptr;
        if (ra && rb) {
          std::vector<RoadHistogram> ha, hb;
          pair_frames(ra->frames, rb->frames, ha, hb, models[c.a].name, models[c.b].name);  // same frames?
          BootstrapResult r = summarize_bootstrap(ra->observed - rb->observed, ra->maxf, rb->maxf,
                                                  options.bootstrap_options.confidence);
          r.frames = static_cast<int64_t>(ha.size());
          c.bootstrap = r;
        }
      }
      out.push_back(std::move(c));
    }
  }
  return out;
}

}  // namespace roadfuse::eval
