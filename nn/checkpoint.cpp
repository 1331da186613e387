#include "nn/checkpoint.h"

#include <charconv>
#include <stdexcept>

#include "nn/safetensors.h"

namespace roadfuse::nn {

namespace {

constexpr char kExtension[] = ".safetensors";
const char* const kReservedKeys[] = {"format",          "config", "epoch", "step", "optimizer",
                                     "hyperparameters", "lr",     "optimizer_steps"};

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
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
  std::string stem = model_path;
  if (ends_with(stem, kExtension)) stem.resize(stem.size() - std::string(kExtension).size());
  return {stem + kExtension, stem + ".optim" + kExtension};
}

void save_checkpoint(const CheckpointPaths& paths, const Module& model, const Optimizer* optimizer,
                     const nlohmann::json& resolved_config, int epoch, int64_t step,
                     const std::map<std::string, std::string>& extra) {
  const auto common = base_metadata(epoch, step, extra);
  if (optimizer) {
    auto metadata = common;
    metadata["optimizer"] = optimizer->kind();
    metadata["hyperparameters"] = optimizer->hyperparameters().dump();
    metadata["lr"] = nlohmann::json(optimizer->lr()).dump();  // round-trips the double exactly
    metadata["optimizer_steps"] = std::to_string(optimizer->steps());
    std::map<std::string, Tensor> state;
    for (auto& [name, t] : optimizer->state()) state.emplace(name, t);
    save_safetensors(paths.optimizer, state, metadata);
  }
  auto metadata = common;
  metadata["config"] = resolved_config.dump();
  save_safetensors(paths.model, model.state_dict(), metadata);
}

CheckpointInfo read_checkpoint_info(const std::string& model_path) {
  return info_of(load_safetensors(model_path), model_path);
}

CheckpointInfo load_checkpoint(const CheckpointPaths& paths, Module& model, Optimizer* optimizer) {
  const SafetensorsFile model_file = load_safetensors(paths.model);
  CheckpointInfo info = info_of(model_file, paths.model);

  SafetensorsFile optim_file;
  double lr = 0.0;
  int64_t optimizer_steps = 0;
  if (optimizer) {
    optim_file = load_safetensors(paths.optimizer);
    const std::string& path = paths.optimizer;
    check_format(optim_file, path);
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

}  // namespace roadfuse::nn
