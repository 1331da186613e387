// Numbers as the reports print them (eval/format.h).
#include "eval/format.h"

#include <cstdio>

namespace roadfuse::eval {

std::string percent_text(double fraction) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.2f", 100.0 * fraction);
  return buf;
}

std::string percent_text(const nlohmann::json& fraction) {
  if (fraction.is_null()) return "n/a";
  return percent_text(fraction.get<double>());
}

std::string csv_field(const std::string& text) {
  if (text.find_first_of(",\"\n") == std::string::npos) return text;
  std::string out = "\"";
  for (char c : text) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

}  // namespace roadfuse::eval
