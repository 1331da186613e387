// `roadfuse init`: the initial weights of a config's model as a checkpoint (what train starts from,
// but for the data-dependent head bias of train.head_bias "prior").
#include <cstdio>
#include <memory>

#include "fusion/model.h"
#include "train/core/checkpoint_io.h"
#include "nn/checkpoint.h"
#include "train/cli/cli.h"
#include "train/cli/options.h"
#include "train/core/outputs.h"
#include "train/core/config.h"

namespace {

struct InitArgs {
  std::string config;
  std::vector<std::string> overrides;
  std::string out;
  bool force = false;
};

// What `init --out` writes: a checkpoint at epoch 0, step 0 (nothing trained).
bool is_untrained_checkpoint(const std::string& path) {
  try {
    const roadfuse::nn::CheckpointInfo info = roadfuse::nn::read_checkpoint_info(path);
    return info.epoch == 0 && info.step == 0;
  } catch (const std::exception&) {
    return false;
  }
}

const roadfuse::cli::Registrar reg{"init", 35, roadfuse::cli::Mpi::one_process, [](CLI::App& app) {
  auto a = std::make_shared<InitArgs>();
  auto* cmd = app.add_subcommand(
      "init",
      "Write the model a config builds, with its initial weights (train.seed), as a checkpoint at\n"
      "epoch 0: to start the same run in PyTorch (scripts/roadfuse_torch.py), to export or inspect\n"
      "an untrained model. Same config and seed, same weights. `train` starts from these, except\n"
      "that with train.head_bias \"prior\" (the default) it sets head.bias from its training data.\n"
      "Example: roadfuse init configs/demo/early_rgb_adi.json --out runs/init.safetensors");
  cmd->add_option("config", a->config, "Config file (JSON, see docs/CONFIG.md)")->required();
  cmd->add_option("--set", a->overrides, "Override a config key: --set train.seed=3 (repeatable)");
  cmd->add_option("--out", a->out, "Checkpoint file to write (.safetensors)")->required();
  roadfuse::cli::add_force_flag(cmd, a->force, "--out");
  cmd->callback([a] {
    using namespace roadfuse;
    const train::RunConfig config = train::load_run_config(a->config, a->overrides);
    train::check_output_file(a->out, "--out", "an untrained checkpoint written by roadfuse init",
                             is_untrained_checkpoint, {config.data.root}, a->force);
    const fusion::FusionModel model(config.model);
    train::RunState state;  // epoch 0, step 0, nothing trained
    train::save_run_checkpoint(a->out, model, nullptr, config.json, state);
    std::printf("%s: initial %s model, %lld parameters (train.seed %llu)\n", a->out.c_str(),
                model.plan().topology.c_str(), static_cast<long long>(model.parameter_count()),
                static_cast<unsigned long long>(config.model.seed));
  });
}};

}  // namespace
