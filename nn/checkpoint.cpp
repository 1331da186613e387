#include "nn/checkpoint.h"

#include <charconv>
#include <filesystem>
#include <stdexcept>
#include <vector>

#include "nn/atomic_file.h"
#include "nn/finite.h"
#include "nn/safetensors.h"

namespace roadfuse::nn {

namespace {

namespace fs = std::filesystem;

constexpr char kExtension[] = ".safetensors";
constexpr char kOptimizerFileKey[] = "optimizer_file";
const char* const kReservedKeys[] = {"format", "config",          "epoch",          "step",
                                     "optimizer", "hyperparameters", "lr", "optimizer_steps",
                                     kOptimizerFileKey};

// Refuses NaN and infinite values, and values no training state holds (nn/finite.h
// first_impossible_value: a negative variance or counter), naming the file and the tensor.
void check_finite(const std::map<std::string, Tensor>& tensors, const std::string& path,
                  const char* when) {
  const std::string bad = first_non_finite(tensors);
  if (!bad.empty())
    throw std::runtime_error(path + ": " + when + ": tensor " + bad +
                             " (non-finite values: a diverged training run?)");
  const std::string impossible = first_impossible_value(tensors);
  if (!impossible.empty())
    throw std::runtime_error(path + ": " + when + ": tensor " + impossible +
                             "; no training run writes this: the file was edited or damaged");
}

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// "runs/a/last.safetensors" and "runs/a/last" -> "runs/a/last".
std::string stem_of(const std::string& model_path) {
  std::string stem = model_path;
  if (ends_with(stem, kExtension)) stem.resize(stem.size() - std::string(kExtension).size());
  return stem;
}

const std::string& meta(const SafetensorsFile& file, const std::string& path, const std::string& key) {
  auto it = file.metadata.find(key);
  if (it == file.metadata.end())
    throw std::runtime_error(path + ": __metadata__: missing key '" + key + "'");
  return it->second;
}

template <class T>
T meta_integer(const SafetensorsFile& file, const std::string& path, const std::string& key) {
  const std::string& text = meta(file, path, key);
  T value{};
  auto [end, err] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (err != std::errc() || end != text.data() + text.size() || value < 0)
    throw std::runtime_error(path + ": __metadata__ '" + key +
                             "': expected a non-negative integer, got '" + text + "'");
  return value;
}

nlohmann::json meta_json(const SafetensorsFile& file, const std::string& path, const std::string& key) {
  try {
    return nlohmann::json::parse(meta(file, path, key));
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(path + ": __metadata__ '" + key + "': not valid JSON: " + e.what());
  }
}

void check_format(const SafetensorsFile& file, const std::string& path) {
  const std::string& format = meta(file, path, "format");
  if (format != kCheckpointFormat)
    throw std::runtime_error(path + ": __metadata__ 'format': expected '" +
                             std::string(kCheckpointFormat) + "', got '" + format + "'");
}

std::map<std::string, std::string> base_metadata(int epoch, int64_t step,
                                                 const std::map<std::string, std::string>& extra) {
  for (const auto& [key, value] : extra)
    for (const char* reserved : kReservedKeys)
      if (key == reserved)
        throw std::invalid_argument("checkpoint: extra metadata key '" + key + "' is reserved");
  if (epoch < 0 || step < 0)
    throw std::invalid_argument("checkpoint: negative epoch or step");
  auto metadata = extra;
  metadata["format"] = kCheckpointFormat;
  metadata["epoch"] = std::to_string(epoch);
  metadata["step"] = std::to_string(step);
  return metadata;
}

CheckpointInfo info_of(const SafetensorsFile& file, const std::string& path) {
  check_format(file, path);
  CheckpointInfo info;
  info.config = meta_json(file, path, "config");
  info.epoch = meta_integer<int>(file, path, "epoch");
  info.step = meta_integer<int64_t>(file, path, "step");
  info.metadata = file.metadata;
  return info;
}

}  // namespace

CheckpointPaths checkpoint_paths(const std::string& dir, const std::string& name) {
  const std::string stem = (dir.empty() ? std::string() : dir + "/") + name;
  return {stem + kExtension, stem + ".optim" + kExtension};
}

CheckpointPaths checkpoint_paths_for(const std::string& model_path) {
  const std::string stem = stem_of(model_path);
  return {stem + kExtension, stem + ".optim" + kExtension};
}

CheckpointPaths checkpoint_paths_at_step(const std::string& model_path, int64_t step) {
  const std::string stem = stem_of(model_path);
  return {stem + kExtension, stem + ".optim.step" + std::to_string(step) + kExtension};
}

namespace {

// The optimizer file a loaded model file names (relative to its folder), or the legacy companion.
std::string committed_optimizer_path(const SafetensorsFile& model_file, const std::string& model_path) {
  const auto it = model_file.metadata.find(kOptimizerFileKey);
  if (it == model_file.metadata.end()) return checkpoint_paths_for(model_path).optimizer;
  const std::string& name = it->second;
  if (name.empty() || fs::path(name).filename().string() != name)
    throw std::runtime_error(model_path + ": __metadata__ '" + kOptimizerFileKey +
                             "': expected a file name, got '" + name + "'");
  return (fs::path(model_path).parent_path() / name).string();
}

}  // namespace

CheckpointPaths committed_checkpoint_paths(const std::string& model_path) {
  const std::string model = stem_of(model_path) + kExtension;
  return {model, committed_optimizer_path(load_safetensors(model), model)};
}

void remove_uncommitted_optimizer_files(const CheckpointPaths& committed) {
  const fs::path model(committed.model);
  const fs::path dir = model.has_parent_path() ? model.parent_path() : fs::path(".");
  const std::string name = stem_of(model.filename().string());
  const std::string legacy = name + ".optim" + kExtension, tagged = name + ".optim.step";
  const std::size_t ext = std::string(kExtension).size();
  const std::string keep = fs::path(committed.optimizer).filename().string();
  std::error_code ec;
  std::vector<std::string> obsolete;
  for (const fs::directory_entry& e : fs::directory_iterator(dir, ec)) {
    const std::string file = e.path().filename().string();
    if (file == keep) continue;
    bool ours = file == legacy;
    if (!ours && file.size() > tagged.size() + ext && file.compare(0, tagged.size(), tagged) == 0 &&
        ends_with(file, kExtension)) {
      const std::string digits = file.substr(tagged.size(), file.size() - tagged.size() - ext);
      ours = digits.find_first_not_of("0123456789") == std::string::npos;
    }
    if (ours) obsolete.push_back(e.path().string());
  }
  for (const std::string& path : obsolete) remove_file(path);
}

void save_checkpoint(const CheckpointPaths& paths, const Module& model, const Optimizer* optimizer,
                     const nlohmann::json& resolved_config, int epoch, int64_t step,
                     const std::map<std::string, std::string>& extra) {
  const auto common = base_metadata(epoch, step, extra);
  const std::map<std::string, Tensor> weights = model.state_dict();
  check_finite(weights, paths.model, "refusing to write the checkpoint");
  std::map<std::string, Tensor> state;
  if (optimizer) {
    for (auto& [name, t] : optimizer->state()) state.emplace(name, t);
    check_finite(state, paths.optimizer, "refusing to write the checkpoint");
  }
  auto metadata = common;
  if (optimizer) {
    auto optim_metadata = common;
    optim_metadata["optimizer"] = optimizer->kind();
    optim_metadata["hyperparameters"] = optimizer->hyperparameters().dump();
    optim_metadata["lr"] = nlohmann::json(optimizer->lr()).dump();  // round-trips the double exactly
    optim_metadata["optimizer_steps"] = std::to_string(optimizer->steps());
    save_safetensors(paths.optimizer, state, optim_metadata);
    metadata[kOptimizerFileKey] = fs::path(paths.optimizer).filename().string();
  }
  metadata["config"] = resolved_config.dump();
  save_safetensors(paths.model, weights, metadata);  // the commit: it names its optimizer file
}

CheckpointInfo read_checkpoint_info(const std::string& model_path) {
  return info_of(load_safetensors(model_path), model_path);
}

namespace {

CheckpointInfo load_pair(const SafetensorsFile& model_file, const CheckpointPaths& paths,
                         Module& model, Optimizer* optimizer) {
  CheckpointInfo info = info_of(model_file, paths.model);
  check_finite(model_file.tensors, paths.model, "refusing to load the checkpoint");

  SafetensorsFile optim_file;
  double lr = 0.0;
  int64_t optimizer_steps = 0;
  if (optimizer) {
    const auto named = model_file.metadata.find(kOptimizerFileKey);
    if (named != model_file.metadata.end() &&
        named->second != fs::path(paths.optimizer).filename().string())
      throw std::runtime_error(paths.model + ": its optimizer state is in " + named->second +
                               ", not " + paths.optimizer);
    optim_file = load_safetensors(paths.optimizer);
    const std::string& path = paths.optimizer;
    check_format(optim_file, path);
    check_finite(optim_file.tensors, path, "refusing to load the checkpoint");
    const int epoch = meta_integer<int>(optim_file, path, "epoch");
    const int64_t step = meta_integer<int64_t>(optim_file, path, "step");
    if (epoch != info.epoch || step != info.step)
      throw std::runtime_error(path + ": from epoch " + std::to_string(epoch) + " step " +
                               std::to_string(step) + ", but " + paths.model + " is from epoch " +
                               std::to_string(info.epoch) + " step " + std::to_string(info.step) +
                               " (an interrupted save?)");
    const std::string& kind = meta(optim_file, path, "optimizer");
    if (kind != optimizer->kind())
      throw std::runtime_error(path + ": __metadata__ 'optimizer': the file holds " + kind +
                               " state, but the optimizer is " + optimizer->kind());
    const nlohmann::json lr_json = meta_json(optim_file, path, "lr");
    if (!lr_json.is_number() || !(lr_json.get<double>() >= 0.0))
      throw std::runtime_error(path + ": __metadata__ 'lr': expected a non-negative number, got " +
                               lr_json.dump());
    lr = lr_json.get<double>();
    optimizer_steps = meta_integer<int64_t>(optim_file, path, "optimizer_steps");
    try {
      optimizer->check_state(optim_file.tensors);
    } catch (const std::runtime_error& e) {
      throw std::runtime_error(path + ": " + e.what());
    }
  }

  try {
    model.load_state_dict(model_file.tensors);  // validates every name and shape before copying
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(paths.model + ": " + e.what());
  }
  if (optimizer) {
    optimizer->load_state(optim_file.tensors);
    optimizer->set_steps(optimizer_steps);
    optimizer->set_lr(lr);
    info.optimizer_metadata = optim_file.metadata;
  }
  return info;
}

}  // namespace

CheckpointInfo load_checkpoint(const CheckpointPaths& paths, Module& model, Optimizer* optimizer) {
  return load_pair(load_safetensors(paths.model), paths, model, optimizer);
}

CheckpointInfo load_committed_checkpoint(const std::string& model_path, Module& model,
                                         Optimizer* optimizer) {
  const std::string path = stem_of(model_path) + kExtension;
  const SafetensorsFile model_file = load_safetensors(path);
  return load_pair(model_file, {path, committed_optimizer_path(model_file, path)}, model, optimizer);
}

}  // namespace roadfuse::nn
