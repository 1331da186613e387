#include "train/core/checkpoint_io.h"

#include <map>
#include <stdexcept>

#include "nn/checkpoint.h"
#include "nn/safetensors.h"
#include "train/core/config_difference.h"

namespace roadfuse::train {

namespace {

constexpr char kStateKey[] = "trainer_state";

// The model section without the keys that change how a model trains, not what it is
// (model.sync_bn; checkpoints from before it existed lack it), and without model.share_weights
// when false, which is what a checkpoint from before that key is.
nlohmann::json architecture_keys(nlohmann::json model) {
  model.erase("sync_bn");
  const auto shared = model.find("share_weights");
  if (shared != model.end() && *shared == false) model.erase(shared);
  return model;
}

// The trainer's state in a checkpoint's metadata (absent in a checkpoint of `init`: its defaults).
// With `model`, the dropout stream is restored into it.
RunState parse_state(const nn::CheckpointInfo& info, const std::string& path, fusion::FusionModel* model) {
  RunState state;
  state.epoch = info.epoch;
  state.step = info.step;
  const auto it = info.metadata.find(kStateKey);
  if (it == info.metadata.end()) return state;
  try {
    const nlohmann::json s = nlohmann::json::parse(it->second);
    state.step_in_epoch = s.at("step_in_epoch").get<int64_t>();
    state.best_val_maxf = s.at("best_val_maxf").get<double>();
    state.best_epoch = s.at("best_epoch").get<int>();
    state.stale_epochs = s.at("stale_epochs").get<int>();
    state.finished = s.at("finished").get<bool>();
    state.fold = s.at("fold").get<int>();
    // Checkpoints from before the dropout stream was saved resume with a fresh one.
    if (model && s.contains("dropout_rng"))
      model->dropout_rng().set_state(s.at("dropout_rng").get<std::vector<uint32_t>>());
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(path + ": metadata '" + kStateKey + "': " + e.what());
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(path + ": metadata '" + kStateKey + "': dropout_rng: " + e.what());
  }
  return state;
}

}  // namespace

std::string architecture_difference(const nlohmann::json& stored, const nlohmann::json& wanted) {
  std::string difference;
  first_difference(architecture_keys(stored.at("model")), architecture_keys(wanted.at("model")), "model", {},
                   difference);
  if (difference.empty())
    first_difference(stored.at("data").at("inputs"), wanted.at("data").at("inputs"), "data.inputs", {}, difference);
  return difference;
}

void check_same_architecture(const nlohmann::json& stored, const nlohmann::json& config, const std::string& path) {
  std::string difference = architecture_difference(stored, config);
  if (difference.empty()) return;
  // first_difference says "X there, Y now": here "there" is the checkpoint, "now" the config.
  if (const std::size_t at = difference.rfind(" there, "); at != std::string::npos)
    difference.replace(at, 8, " in the checkpoint, ");
  if (difference.size() >= 4 && difference.compare(difference.size() - 4, 4, " now") == 0)
    difference.replace(difference.size() - 4, 4, " in the config");
  throw std::runtime_error(path + ": the checkpoint is of a different architecture than the config (first "
                           "difference: " + difference + ")");
}

void save_run_checkpoint(const std::string& path, const fusion::FusionModel& model,
                         const nn::Optimizer* optimizer, const nlohmann::json& config,
                         const RunState& state, const nlohmann::json& provenance) {
  const nlohmann::json s = {{"step_in_epoch", state.step_in_epoch},
                            {"best_val_maxf", state.best_val_maxf},
                            {"best_epoch", state.best_epoch},
                            {"stale_epochs", state.stale_epochs},
                            {"finished", state.finished},
                            {"fold", state.fold},
                            {"dropout_rng", model.dropout_rng().state()}};
  std::map<std::string, std::string> extra = {{kStateKey, s.dump()}};
  if (!provenance.is_null()) extra["provenance"] = provenance.dump();
  if (!optimizer) {
    nn::save_checkpoint(nn::checkpoint_paths_for(path), model, nullptr, config, state.epoch,
                        state.step, extra);
    return;
  }
  // The pair as one unit (nn/checkpoint.h): the optimizer file under a step-tagged name, then the
  // model file naming it; until that rename the previous pair is whole. A kill at any point
  // leaves `path` naming an optimizer file that exists, from the same save.
  const nn::CheckpointPaths paths = nn::checkpoint_paths_at_step(path, state.step);
  nn::save_checkpoint(paths, model, optimizer, config, state.epoch, state.step, extra);
  nn::remove_uncommitted_optimizer_files(paths);
}

nlohmann::json checkpoint_config(const std::string& path) {
  return nn::read_checkpoint_info(path).config;
}

void check_stream_norms(const std::string& path, const std::map<std::string, nn::Tensor>& tensors) {
  for (const auto& [name, t] : tensors) {
    if (name.rfind("shared.", 0) != 0) continue;
    if (name.find(".bn1.") == std::string::npos && name.find(".bn2.") == std::string::npos) continue;
    throw std::runtime_error(
        path + ": a Siamese checkpoint (model.share_weights with model.batch_norm) whose streams share "
        "one batch norm per layer (" + name + "); Siamese streams keep their batch norm per stream "
        "(streams.<name>.enc.0.bn1 and so on), and the shared running statistics, updated by every "
        "stream, fit none of them. It cannot be loaded: train the config again (roadfuse train, "
        "or roadfuse cv), or train it without model.share_weights");
  }
}

RunState load_run_checkpoint(const std::string& path, fusion::FusionModel& model,
                             nn::Optimizer* optimizer, const nlohmann::json& config) {
  check_same_architecture(nn::read_checkpoint_info(path).config, config, path);
  nn::CheckpointInfo info;
  try {
    info = nn::load_committed_checkpoint(path, model, optimizer);
  } catch (const std::runtime_error&) {
    // A checkpoint of shared batch norm fails the strict load; say why rather than list names.
    if (model.plan().stream_norms) check_stream_norms(path, nn::load_safetensors(path).tensors);
    throw;
  }
  return parse_state(info, path, &model);
}

RunState checkpoint_state(const std::string& path) {
  return parse_state(nn::read_checkpoint_info(path), path, nullptr);
}

std::string inputs_text(const std::vector<std::string>& inputs) {
  std::string s;
  for (const auto& m : inputs) s += (s.empty() ? "" : "+") + m;
  return s;
}

}  // namespace roadfuse::train
