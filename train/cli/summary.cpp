// `roadfuse summary`: the model of a config as a table of layers, shapes, parameters and MACs.
#include <cstdio>
#include <memory>

#include "train/core/config.h"
#include "fusion/model.h"
#include "fusion/summary.h"
#include "train/cli/cli.h"
#include "train/cli/options.h"

namespace {

struct SummaryArgs {
  std::string config;
  std::vector<std::string> overrides;
  int64_t height = 0;
  int64_t width = 0;
};

const roadfuse::cli::Registrar reg{"summary", 30, roadfuse::cli::Mpi::one_process, [](CLI::App& app) {
  auto a = std::make_shared<SummaryArgs>();
  auto* cmd = app.add_subcommand(
      "summary",
      "Print the model a config builds: every layer with its output shape, parameter count and\n"
      "multiply-accumulates for one image (from one forward of a zero image), and the totals.\n"
      "The input size defaults to data.height x data.width.\n"
      "Example: roadfuse summary configs/thesis/early_rgb_adi.json --height 128 --width 416");
  cmd->add_option("config", a->config, "Config file (JSON, see docs/CONFIG.md)")->required();
  cmd->add_option("--set", a->overrides, "Override a config key: --set model.base=32 (repeatable)");
  cmd->add_option("--height", a->height, "Input height (default data.height)")
      ->check(roadfuse::cli::whole_number_in(1, 1 << 20, "an input height in pixels"));
  cmd->add_option("--width", a->width, "Input width (default data.width)")
      ->check(roadfuse::cli::whole_number_in(1, 1 << 20, "an input width in pixels"));
  cmd->callback([a] {
    using namespace roadfuse;
    const train::RunConfig config = train::load_run_config(a->config, a->overrides);
    fusion::FusionModel model(config.model);
    const int64_t height = a->height > 0 ? a->height : config.data.height;
    const int64_t width = a->width > 0 ? a->width : config.data.width;
    const fusion::Summary summary = fusion::summarize(model, height, width);
    std::string inputs;
    for (const auto& m : model.modalities()) inputs += (inputs.empty() ? "" : "+") + m;
    std::printf("%s: %s fusion of %s (%d input channels), depth %d, base %d%s\n\n",
                a->config.c_str(), model.plan().topology.c_str(), inputs.c_str(),
                model.input_channels(), model.depth(), config.model.base,
                config.model.batch_norm ? ", batch norm" : "");
    std::fputs(fusion::format_summary(summary).c_str(), stdout);
  });
}};

}  // namespace
