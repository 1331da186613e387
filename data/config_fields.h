#pragma once
// Typed reads of the resolved `data` config section with errors that name the key
// ("data.augment.copies: expected an integer, got \"ten\""). The loader in fusion/config.h fills
// in every default; these only guard against a section built by hand (tests, tools).
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace roadfuse::data::config_fields {

// `dotted` is relative to the data section, e.g. "augment.copies".
const nlohmann::json& field(const nlohmann::json& data_config, const std::string& dotted);
int get_int(const nlohmann::json& data_config, const std::string& dotted);
double get_number(const nlohmann::json& data_config, const std::string& dotted);
bool get_bool(const nlohmann::json& data_config, const std::string& dotted);
std::string get_string(const nlohmann::json& data_config, const std::string& dotted);
std::vector<std::string> get_strings(const nlohmann::json& data_config, const std::string& dotted);

}  // namespace roadfuse::data::config_fields
