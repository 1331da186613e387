#include "train/core/metrics_log.h"

#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "nn/atomic_file.h"

namespace roadfuse::train {

MetricsLog::MetricsLog(std::string dir) : dir_(std::move(dir)) {
  const std::string path = dir_ + "/metrics.jsonl";
  if (!std::filesystem::exists(path)) return;
  std::istringstream in(nn::read_file(path));
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty()) continue;
    try {
      records_.push_back(nlohmann::json::parse(line));
    } catch (const nlohmann::json::exception& e) {
      throw std::runtime_error(path + ": line " + std::to_string(number) + ": " + e.what());
    }
  }
}

void MetricsLog::append(nlohmann::json record) {
  records_.push_back(std::move(record));
  flush();
}

void MetricsLog::truncate_after(int64_t step) {
  std::erase_if(records_, [step](const nlohmann::json& r) { return r.value("step", int64_t{0}) > step; });
  flush();
}

void MetricsLog::flush() const {
  std::string jsonl;
  std::vector<std::string> columns;
  std::set<std::string> seen;
  for (const auto& r : records_) {
    jsonl += r.dump() + "\n";
    for (const auto& [key, value] : r.items())
      if (seen.insert(key).second) columns.push_back(key);
  }
  std::string csv;
  for (std::size_t i = 0; i < columns.size(); ++i) csv += (i ? "," : "") + columns[i];
  csv += "\n";
  for (const auto& r : records_) {
    for (std::size_t i = 0; i < columns.size(); ++i) {
      if (i) csv += ",";
      auto it = r.find(columns[i]);
      if (it == r.end() || it->is_null()) continue;
      csv += it->is_string() ? it->get<std::string>() : it->dump();
    }
    csv += "\n";
  }
  nn::write_file_atomic(dir_ + "/metrics.jsonl", jsonl);
  nn::write_file_atomic(dir_ + "/metrics.csv", csv);
}

}  // namespace roadfuse::train
