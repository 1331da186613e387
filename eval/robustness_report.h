#pragma once
// The tables of `roadfuse robustness` (train/apply/robustness.h) from its report JSON:
// robustness.md (MaxF per model and corruption, relative robustness, per severity) and
// robustness.csv (one row per model, corruption, severity and view, as fractions).
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace roadfuse::eval {

// Fills a model row's summary from its cells, per view it has a clean score in: each applying
// corruption's mean_maxf over its severities (1-5; severity 0, the identity, only when nothing
// else was asked) and relative (mean / clean), and the row's mean_maxf and mean_relative over
// those corruptions (null where none applies or the clean MaxF is 0).
void summarise_robustness(nlohmann::json& model, const std::vector<std::string>& corruptions,
                          const std::vector<int>& severities);

std::string robustness_markdown(const nlohmann::json& report);
std::string robustness_csv(const nlohmann::json& report);

}  // namespace roadfuse::eval
