#pragma once
// The tables of `roadfuse ensemble` (train/apply/ensemble.h) from its report JSON: ensemble.md
// (members, then per view and category the merged map, each member and their mean, in %) and
// ensemble.csv (the same rows as fractions).
#include <nlohmann/json.hpp>

#include <string>

namespace roadfuse::eval {

// The members' scores ({"perspective": {"um": {maxf, ap, precision, recall, iou}, ...}, ...})
// averaged field by field, per view and category present in every member.
nlohmann::json mean_of_members(const nlohmann::json& members);

std::string ensemble_markdown(const nlohmann::json& report);
std::string ensemble_csv(const nlohmann::json& report);

}  // namespace roadfuse::eval
