#pragma once
// The run's metrics log: one JSON object per record in metrics.jsonl and the same records as
// rows of metrics.csv. Both files are rewritten atomically from memory after every append, so a
// crash never leaves a torn line, and a resumed run drops the records after its checkpoint.
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace roadfuse::train {

class MetricsLog {
 public:
  // Loads the records already in `dir`/metrics.jsonl, if any.
  explicit MetricsLog(std::string dir);
  // Appends a record; every record has "kind" ("step" or "epoch") and "step".
  void append(nlohmann::json record);
  // Drops the records whose "step" is beyond `step` (resume from a checkpoint taken at `step`).
  void truncate_after(int64_t step);
  const std::vector<nlohmann::json>& records() const { return records_; }

 private:
  void flush() const;
  std::string dir_;
  std::vector<nlohmann::json> records_;
};

}  // namespace roadfuse::train
