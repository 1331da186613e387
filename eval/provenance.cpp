#include "eval/provenance.h"

#include <algorithm>
#include <cstdio>
#include <ctime>
#include <sstream>

#include "data/hash.h"
#include "nn/build_info.h"
#include "nn/precision.h"
#include "nn/threads.h"

namespace roadfuse::eval {

namespace {

void erase_path(nlohmann::json& config, const std::string& path) {
  const auto dot = path.find('.');
  const std::string section = path.substr(0, dot), key = path.substr(dot + 1);
  if (config.is_object() && config.contains(section) && config[section].is_object())
    config[section].erase(key);
}

nlohmann::json without_ignored(nlohmann::json config) {
  if (config.is_array()) {
    for (auto& c : config) c = without_ignored(c);
    return config;
  }
  for (const std::string& path : fingerprint_ignored_keys()) erase_path(config, path);
  return config;
}

std::string precision_of(const nlohmann::json& config) {
  if (config.is_array()) {
    std::string joined;
    for (const auto& c : config) {
      const std::string p = precision_of(c);
      if (("+" + joined + "+").find("+" + p + "+") == std::string::npos)
        joined += (joined.empty() ? "" : "+") + p;
    }
    return joined;
  }
  if (config.is_object() && config.contains("train") && config["train"].contains("precision"))
    return config["train"]["precision"].get<std::string>();
  return "fp32";
}

std::string join(const nlohmann::json& names) {
  std::string s;
  for (const auto& n : names) s += (s.empty() ? "" : ", ") + n.get<std::string>();
  return s.empty() ? "none" : s;
}

}  // namespace

const std::vector<std::string>& fingerprint_ignored_keys() {
  static const std::vector<std::string> keys = {"data.root", "data.cache_dir", "train.threads",
                                                "train.log_every", "train.tensorboard"};
  return keys;
}

std::string config_fingerprint(const nlohmann::json& config) {
  return data::hex64(data::fnv1a64(without_ignored(config).dump()));
}

std::string combined_fingerprint(const std::vector<std::string>& fingerprints) {
  std::vector<std::string> distinct;
  for (const std::string& f : fingerprints)
    if (std::find(distinct.begin(), distinct.end(), f) == distinct.end()) distinct.push_back(f);
  if (distinct.empty()) return "";
  if (distinct.size() == 1) return distinct.front();
  std::string list;
  for (const std::string& f : distinct) list += f + ",";
  return data::hex64(data::fnv1a64(list));
}

std::string iso8601_utc(std::chrono::system_clock::time_point time) {
  const std::time_t t = std::chrono::system_clock::to_time_t(time);
  std::tm utc{};
  gmtime_r(&t, &utc);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &utc);
  return buf;
}

ProvenanceClock::ProvenanceClock()
    : start_(std::chrono::system_clock::now()), steady_start_(std::chrono::steady_clock::now()) {}

nlohmann::json ProvenanceClock::record(const nlohmann::json& config,
                                       const std::string& dataset_fingerprint, int ranks) const {
  const auto end = std::chrono::system_clock::now();
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - steady_start_).count();
  nlohmann::json r;
  r["roadfuse"] = {{"version", nn::version()}, {"commit", nn::git_commit()}};
  r["compiler"] = nn::compiler();
  r["isa"] = {{"compiled", nn::compiled_isa()},
              {"cpu", nn::cpu_isa()},
              {"conv_kernels", nn::conv_kernels()},
              {"bf16_kernels", nn::bf16_supported()},
              {"eigen", nn::eigen_simd()}};
  r["precision"] = precision_of(config);
  r["cpu"] = nn::cpu_model();
  r["host"] = nn::host_name();
  r["threads"] = nn::num_threads();
  r["ranks"] = ranks;
  r["start"] = iso8601_utc(start_);
  r["end"] = iso8601_utc(end);
  // Milliseconds: a record written twice from the same numbers differs only where time passed.
  r["wall_seconds"] = static_cast<double>(static_cast<long long>(wall * 1000.0 + 0.5)) / 1000.0;
  r["config_fingerprint"] = config_fingerprint(config);
  r["dataset_fingerprint"] =
      dataset_fingerprint.empty() ? nlohmann::json(nullptr) : nlohmann::json(dataset_fingerprint);
  return r;
}

std::string provenance_markdown(const nlohmann::json& p) {
  if (p.is_null()) return "";
  const auto text = [&](const char* key) {
    return p.contains(key) && p[key].is_string() ? p[key].get<std::string>() : std::string("unknown");
  };
  const nlohmann::json& isa = p.value("isa", nlohmann::json::object());
  std::ostringstream md;
  md << "## Provenance\n\n";
  const nlohmann::json& build = p.value("roadfuse", nlohmann::json::object());
  md << "- roadfuse " << build.value("version", "?") << ", commit " << build.value("commit", "unknown")
     << ", " << text("compiler") << "\n";
  md << "- CPU: " << text("cpu") << "; instruction sets compiled in: "
     << join(isa.value("compiled", nlohmann::json::array())) << "; on the CPU: "
     << join(isa.value("cpu", nlohmann::json::array())) << "; convs: " << isa.value("conv_kernels", "?")
     << " in " << text("precision") << "\n";
  md << "- " << p.value("threads", 0) << " thread(s) x " << p.value("ranks", 1) << " rank(s) on "
     << text("host") << "\n";
  char wall[64];
  std::snprintf(wall, sizeof wall, "%.1f", p.value("wall_seconds", 0.0));
  md << "- " << text("start") << " to " << text("end") << " (" << wall << " s)\n";
  md << "- config fingerprint " << text("config_fingerprint") << ", dataset fingerprint "
     << (p.contains("dataset_fingerprint") && p["dataset_fingerprint"].is_string()
             ? p["dataset_fingerprint"].get<std::string>()
             : std::string("none"))
     << "\n";
  return md.str();
}

}  // namespace roadfuse::eval
