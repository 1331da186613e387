#include "eval/degenerate.h"

#include <cmath>
#include <cstdio>

namespace roadfuse::eval {

namespace {

std::string pct(double fraction) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.2f %%", fraction * 100.0);
  return buf;
}

}  // namespace

DegenerateCheck check_degenerate(const RoadMetrics& m) {
  DegenerateCheck c;
  if (m.positives <= 0 || m.negatives <= 0) return c;
  const double share = static_cast<double>(m.positives) / static_cast<double>(m.positives + m.negatives);
  if (m.tp + m.fp == 0) {
    c.degenerate = true;
    c.reason = "predicts no road at its MaxF threshold";
  } else if (m.fn + m.tn == 0) {
    c.degenerate = true;
    c.reason = "predicts road everywhere at its MaxF threshold (precision " + pct(m.precision) +
               " = the road share)";
  } else if (m.recall >= kDegenerateRecall && std::fabs(m.precision - share) <= kDegeneratePrecisionMargin) {
    c.degenerate = true;
    c.reason = "recall " + pct(m.recall) + " with precision " + pct(m.precision) + ", the road share " +
               pct(share) + " (all road)";
  }
  return c;
}

DegenerateCheck check_degenerate(const RoadHistogram& h) {
  DegenerateCheck c;
  int occupied = 0, byte = 0;
  for (int b = 0; b < kThresholdCount; ++b)
    if (h.road[b] + h.non_road[b] > 0) {
      ++occupied;
      byte = b;
    }
  if (occupied == 1 && h.positives() > 0 && h.negatives() > 0) {
    c.degenerate = true;
    c.reason = "the same probability (byte " + std::to_string(byte) + ") for every pixel of the test set";
  }
  return c;
}

ModelDegeneracy check_degenerate(const ModelResult& model, const std::string& category) {
  ModelDegeneracy d;
  std::string first_reason;
  int judged = 0;
  for (const FoldResult& f : model.folds) {
    auto it = f.perspective.find(category);
    if (it == f.perspective.end()) continue;
    ++judged;
    DegenerateCheck c;
    if (!f.frames.empty()) {
      RoadHistogram pooled;
      for (const FrameHistogram& frame : f.frames)
        if (category == RoadEvaluator::kAll || frame.category == category) pooled += frame.histogram;
      c = check_degenerate(pooled);
    }
    if (!c.degenerate) c = check_degenerate(it->second);
    if (!c.degenerate) continue;
    d.degenerate = true;
    d.folds.push_back(f.fold);
    if (first_reason.empty()) first_reason = c.reason;
  }
  if (!d.degenerate) return d;
  std::string folds;
  for (std::size_t i = 0; i < d.folds.size(); ++i) folds += (i ? ", " : "") + std::to_string(d.folds[i]);
  d.reason = std::string(d.folds.size() == 1 ? "fold " : "folds ") + folds + " of " + std::to_string(judged) +
             ": " + first_reason;
  return d;
}

}  // namespace roadfuse::eval
