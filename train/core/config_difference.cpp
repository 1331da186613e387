// The first key where two configs differ (train/core/config_difference.h).
#include "train/core/config_difference.h"

#include <algorithm>

namespace roadfuse::train {

void first_difference(const nlohmann::json& there, const nlohmann::json& now, const std::string& path,
                      const std::vector<std::string>& ignored, std::string& out) {
  if (!out.empty()) return;
  if (!there.is_object() || !now.is_object()) {
    if (there != now) out = path + ": " + there.dump() + " there, " + now.dump() + " now";
    return;
  }
  const auto skip = [&](const std::string& key) {
    return std::find(ignored.begin(), ignored.end(), key) != ignored.end();
  };
  for (auto it = now.begin(); it != now.end() && out.empty(); ++it) {
    const std::string key = path + "." + it.key();
    if (skip(key)) continue;
    if (!there.contains(it.key()))
      out = key + ": absent there, " + it.value().dump() + " now";
    else
      first_difference(there.at(it.key()), it.value(), key, ignored, out);
  }
  for (auto it = there.begin(); it != there.end() && out.empty(); ++it)
    if (!now.contains(it.key()) && !skip(path + "." + it.key()))
      out = path + "." + it.key() + ": " + it.value().dump() + " there, absent now";
}

}  // namespace roadfuse::train
