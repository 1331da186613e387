#pragma once
// Where a number came from: the provenance record that report.json, each fold's metrics.json and
// every checkpoint's metadata carry, and the "Provenance" block at the end of report.md.
//
// The record (JSON):
//   roadfuse: {version, commit}       the build (nn/build_info.h); commit "<sha>[-dirty]" or "unknown"
//   compiler                          "GCC 12.2.0"
//   isa: {compiled, cpu, conv_kernels, bf16_kernels, eigen}
//                                     instruction sets by /proc/cpuinfo's names ("fma", "avx2",
//                                     "avx512f", "avx512_bf16") that the build compiled in and
//                                     that the CPU has; the stride-1 conv kernels, whether the
//                                     bf16 ones can run here (nn/precision.h), Eigen's vector units
//   precision                         train.precision of the run ("fp32", "bf16")
//   cpu, host                         /proc/cpuinfo's model name; the host name
//   threads, ranks                    the engine's threads (per rank) and the MPI ranks
//   start, end                        ISO 8601 UTC, to the second ("2025-01-31T12:00:00Z")
//   wall_seconds                      steady-clock seconds from start to end
//   config_fingerprint                config_fingerprint() of the resolved config
//   dataset_fingerprint               data::dataset_fingerprint() of the cache (data/fingerprint.h)
// start and end are those of the process's work on that file: a resumed training run's start is
// when it resumed; a report written again over finished folds records that process's time.
#include <nlohmann/json.hpp>

#include <chrono>
#include <string>
#include <vector>

namespace roadfuse::eval {

// The keys a config fingerprint leaves out: where the data lives and how a run runs, not what
// it computes (the same keys a run folder may change and still continue, train/runs/runs.h).
const std::vector<std::string>& fingerprint_ignored_keys();  // "data.root", "train.threads", ...
// 16 hex digits of FNV-1a 64 over the resolved config's JSON without those keys; an array of
// configs (an ablation's runs) hashes them in order.
std::string config_fingerprint(const nlohmann::json& config);

// The dataset fingerprint of a report over several runs: their one fingerprint where they all
// share it (duplicates count once, in order), else the FNV-1a 64 of the list ("" for a run
// without one).
std::string combined_fingerprint(const std::vector<std::string>& fingerprints);

// "2025-01-31T12:00:00Z".
std::string iso8601_utc(std::chrono::system_clock::time_point time);

// Started at construction; record() describes the work from then until the call.
class ProvenanceClock {
 public:
  ProvenanceClock();
  // `config` the resolved config or an array of them (its train.precision is recorded; an
  // array's distinct ones, joined by "+"), `dataset_fingerprint` as
  // data::dataset_fingerprint (empty: recorded as null), `ranks` the MPI ranks of the job.
  nlohmann::json record(const nlohmann::json& config, const std::string& dataset_fingerprint,
                        int ranks) const;
  std::chrono::system_clock::time_point start() const { return start_; }

 private:
  std::chrono::system_clock::time_point start_;
  std::chrono::steady_clock::time_point steady_start_;
};

// The "## Provenance" block for the end of report.md: a few lines, "" for a null record.
std::string provenance_markdown(const nlohmann::json& provenance);

}  // namespace roadfuse::eval
