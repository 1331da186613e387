#pragma once
// Numbers as the reports print them.
#include <nlohmann/json.hpp>

#include <string>

namespace roadfuse::eval {

// A fraction in percent with 2 decimals, as the thesis prints scores: 0.97021 -> "97.02".
std::string percent_text(double fraction);
// The same for a JSON number; "n/a" for null (a cell that does not apply).
std::string percent_text(const nlohmann::json& fraction);

// A CSV field: as it is, or quoted (quotes doubled) when it holds a comma, quote or newline.
std::string csv_field(const std::string& text);

}  // namespace roadfuse::eval
