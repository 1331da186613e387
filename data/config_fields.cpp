#include "data/config_fields.h"

#include <stdexcept>

namespace roadfuse::data::config_fields {

namespace {
[[noreturn]] void wrong_type(const std::string& dotted, const char* expected,
                             const nlohmann::json& got) {
  throw std::runtime_error("data." + dotted + ": expected " + expected + ", got " + got.dump());
}
}  // namespace

const nlohmann::json& field(const nlohmann::json& data_config, const std::string& dotted) {
  const nlohmann::json* node = &data_config;
  std::size_t start = 0;
  while (true) {
    const std::size_t dot = dotted.find('.', start);
    const std::string key = dotted.substr(start, dot == std::string::npos ? dotted.npos : dot - start);
    if (!node->is_object() || !node->contains(key))
      throw std::runtime_error("data." + dotted +
                               ": missing (expected the resolved data section, every default filled in)");
    node = &(*node)[key];
    if (dot == std::string::npos) return *node;
    start = dot + 1;
  }
}

int get_int(const nlohmann::json& data_config, const std::string& dotted) {
  const auto& v = field(data_config, dotted);
  if (!v.is_number_integer()) wrong_type(dotted, "an integer", v);
  return v.get<int>();
}

double get_number(const nlohmann::json& data_config, const std::string& dotted) {
  const auto& v = field(data_config, dotted);
  if (!v.is_number()) wrong_type(dotted, "a number", v);
  return v.get<double>();
}

bool get_bool(const nlohmann::json& data_config, const std::string& dotted) {
  const auto& v = field(data_config, dotted);
  if (!v.is_boolean()) wrong_type(dotted, "true or false", v);
  return v.get<bool>();
}

std::string get_string(const nlohmann::json& data_config, const std::string& dotted) {
  const auto& v = field(data_config, dotted);
  if (!v.is_string()) wrong_type(dotted, "a string", v);
  return v.get<std::string>();
}

std::vector<std::string> get_strings(const nlohmann::json& data_config, const std::string& dotted) {
  const auto& v = field(data_config, dotted);
  if (!v.is_array()) wrong_type(dotted, "an array of strings", v);
  std::vector<std::string> out;
  for (const auto& item : v) {
    if (!item.is_string()) wrong_type(dotted, "an array of strings", v);
    out.push_back(item.get<std::string>());
  }
  return out;
}

}  // namespace roadfuse::data::config_fields
