// Comparing cv runs made separately (train/runs/compare.h).
#include "train/runs/compare.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <stdexcept>

#include "eval/comparison.h"
#include "eval/provenance.h"
#include "eval/report_html.h"
#include "train/runs/runs.h"

namespace roadfuse::train {
namespace fs = std::filesystem;
namespace {

nlohmann::json read_json(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path.string() + ": cannot open");
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(path.string() + ": not valid JSON: " + e.what());
  }
}

nlohmann::json resolved_config(const std::string& run_dir) {
  const fs::path path = fs::path(run_dir) / "config.resolved.json";
  if (!fs::is_regular_file(path))
    throw std::runtime_error(run_dir + ": not a cv or train run folder (no config.resolved.json; roadfuse cv and train write one)");
  return read_json(path);
}

std::vector<int> fold_numbers(const eval::ModelResult& m) {
  std::vector<int> folds;
  for (const auto& f : m.folds) folds.push_back(f.fold);
  return folds;
}

std::string fold_list(const std::vector<int>& folds) {
  std::string s;
  for (int f : folds) s += (s.empty() ? "" : ", ") + std::to_string(f);
  return s.empty() ? "none" : s;
}

// The dataset fingerprint a run recorded in its provenance (report.json, or a train run's
// metrics.json), "" where it recorded none.
std::string recorded_dataset_fingerprint(const std::string& run_dir) {
  for (const char* name : {"report.json", "metrics.json"}) {
    const fs::path path = fs::path(run_dir) / name;
    if (!fs::is_regular_file(path)) continue;
    const nlohmann::json j = read_json(path);
    if (j.contains("provenance") && j["provenance"].is_object()) {
      const nlohmann::json& f = j["provenance"].value("dataset_fingerprint", nlohmann::json());
      if (f.is_string()) return f.get<std::string>();
    }
  }
  return "";
}

}  // namespace

eval::ModelResult cv_run_result(const std::string& run_dir) {
  const nlohmann::json config = resolved_config(run_dir);
  eval::ModelResult m;
  m.name = fs::absolute(run_dir).lexically_normal().filename().string();
  if (m.name.empty()) m.name = run_dir;
  m.topology = config.at("model").value("topology", std::string());
  for (const auto& input : config.at("data").value("inputs", nlohmann::json::array()))
    m.inputs += (m.inputs.empty() ? "" : "+") + input.get<std::string>();
  const fs::path single = fs::path(run_dir) / "metrics.json";
  if (fs::is_regular_file(single)) {  // a train run: its one fold (or the plain split, as fold 0)
    const nlohmann::json j = read_json(single);
    if (!j.contains("test")) throw std::runtime_error(single.string() + ": holds no test scores (field 'test')");
    m.folds.push_back(fold_result(std::max(0, j.value("fold", 0)), j.at("test"), run_dir));
    return m;
  }
  const int folds = config.at("data").at("folds").get<int>();
  for (int k = 0; k < folds; ++k) {
    const fs::path fold_dir = fs::path(run_dir) / ("fold_" + std::to_string(k));
    const fs::path metrics = fold_dir / "metrics.json";
    if (!fs::is_regular_file(metrics))
      throw std::runtime_error(fold_dir.string() + ": unfinished (no metrics.json): run the cv again to finish it");
    const nlohmann::json j = read_json(metrics);
    if (!j.contains("test"))
      throw std::runtime_error(metrics.string() + ": holds no test scores (field 'test')");
    m.folds.push_back(fold_result(k, j.at("test"), fold_dir.string()));
  }
  return m;
}

nlohmann::json compare_runs(const std::vector<std::string>& run_dirs, const std::string& out_dir) {
  if (run_dirs.size() < 2) throw std::runtime_error("compare: give two or more cv run folders");
  const eval::ProvenanceClock clock;
  nlohmann::json configs = nlohmann::json::array();
  std::vector<eval::ModelResult> models;
  std::vector<nlohmann::json> splits;
  for (const std::string& dir : run_dirs) {
    models.push_back(cv_run_result(dir));
    // What decides the folds and the test frames (besides the frames themselves).
    configs.push_back(resolved_config(dir));
    const nlohmann::json data = configs.back().at("data");
    nlohmann::json split = nlohmann::json::object();
    for (const char* key : {"seed", "test_frames", "folds", "val_fraction", "max_frames"})
      split[key] = data.contains(key) ? data.at(key) : nlohmann::json();
    splits.push_back(split);
  }
  for (std::size_t i = 1; i < models.size(); ++i) {
    if (splits[i] != splits[0])
      throw std::runtime_error("compare: " + run_dirs[i] + " splits its frames otherwise than " + run_dirs[0] +
                               " (data " + splits[i].dump() + " against " + splits[0].dump() +
                               "): their folds and test frames differ");
    if (fold_numbers(models[i]) != fold_numbers(models[0]))
      throw std::runtime_error("compare: " + run_dirs[i] + " has folds " + fold_list(fold_numbers(models[i])) +
                               ", " + run_dirs[0] + " has " + fold_list(fold_numbers(models[0])));
  }
  // Frames of the same fold must be the same test frames (eval::compare_models checks where the
  // folds kept their per-frame counts; without them, the frame counts per category must agree).
  for (std::size_t i = 1; i < models.size(); ++i)
    for (std::size_t f = 0; f < models[i].folds.size(); ++f)
      for (const auto& [category, metrics] : models[0].folds[f].perspective) {
        const auto& other = models[i].folds[f].perspective;
        const auto it = other.find(category);
        if (it == other.end() || it->second.frames != metrics.frames)
          throw std::runtime_error("compare: " + run_dirs[i] + " fold " + std::to_string(models[i].folds[f].fold) +
                                   " scored other test frames than " + run_dirs[0] + " (category " + category + ")");
      }
  std::map<std::string, int> names;
  for (const auto& m : models) ++names[m.name];
  for (std::size_t i = 0; i < models.size(); ++i)
    if (names[models[i].name] > 1) models[i].name = run_dirs[i];
  // The runs' datasets: their one fingerprint, or the FNV-1a 64 of the list where they differ
  // (as an ablation over several caches records), "" where a run recorded none.
  std::vector<std::string> fingerprints;
  for (const std::string& dir : run_dirs) fingerprints.push_back(recorded_dataset_fingerprint(dir));
  const std::string dataset = eval::combined_fingerprint(fingerprints);
  eval::ReportOptions options;
  options.title = "Comparison of cv runs";
  options.runs = nlohmann::json::array();
  for (std::size_t i = 0; i < models.size(); ++i)
    options.runs.push_back({{"name", models[i].name},
                            {"folder", fs::absolute(run_dirs[i]).lexically_normal().string()}});
  fs::create_directories(out_dir);
  try {
    options.provenance = clock.record(configs, dataset, 1);
    eval::write_report(out_dir, models, options, "compare");
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(std::string("compare: the runs were not scored on the same test frames: ") + e.what());
  }
  eval::write_report_html(out_dir, eval::ReportKind::compare);
  nlohmann::json json = eval::report_json(models, options);
  json["provenance"] = options.provenance;
  json["runs"] = options.runs;
  return json;
}

}  // namespace roadfuse::train
