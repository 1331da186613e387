#include "data/fingerprint.h"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <stdexcept>

#include "data/cache.h"
#include "data/hash.h"
#include "nn/atomic_file.h"

namespace roadfuse::data {

namespace {

nlohmann::json read_json(const std::string& path) {
  if (!std::filesystem::exists(path))
    throw std::runtime_error(path + ": missing (the dataset fingerprint needs a complete cache)");
  try {
    return nlohmann::json::parse(nn::read_file(path));
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(path + ": " + e.what());
  }
}

}  // namespace

std::string dataset_fingerprint(const std::string& cache_dir) {
  nlohmann::json index = read_json(cache_dir + "/index.json");
  const nlohmann::json splits = read_json(cache_dir + "/splits.json");
  index.erase("hash");  // of the key, root included
  if (index.contains("key") && index["key"].is_object()) index["key"].erase("root");
  const nlohmann::json both = {{"index", index}, {"splits", splits}};
  return hex64(fnv1a64(both.dump()));
}

std::string dataset_fingerprint(const DataOptions& options) {
  return dataset_fingerprint(cache_dir_for(options));
}

}  // namespace roadfuse::data
