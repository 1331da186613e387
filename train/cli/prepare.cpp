// `roadfuse prepare`: builds the training cache of a config's data section (data/cache.h).
#include <chrono>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "data/cache.h"
#include "train/core/config.h"
#include "nn/threads.h"
#include "train/cli/cli.h"
#include "train/cli/options.h"
#include "train/core/outputs.h"

namespace {

const roadfuse::cli::Registrar reg{"prepare", 20, roadfuse::cli::Mpi::one_process, [](CLI::App& app) {
  auto config = std::make_shared<std::string>();
  auto overrides = std::make_shared<std::vector<std::string>>();
  auto strict = std::make_shared<bool>(false);
  auto* cmd = app.add_subcommand(
      "prepare",
      "Build the training cache of CONFIG's data section: every source frame and augmented copy\n"
      "at training resolution, with the test/fold/train/val split by source frame, in\n"
      "data.cache_dir/<hash of the data config>/. An existing complete cache is reused.\n"
      "Example: roadfuse prepare configs/demo/early_rgb_adi.json --set data.max_frames=20");
  cmd->add_option("config", *config, "Run config (JSON, see docs/CONFIG.md)")->required();
  cmd->add_option("--set", *overrides, "Override a config key, e.g. --set data.inputs=[\"rgb\",\"adi\"]");
  roadfuse::cli::add_strict_flag(cmd, *strict);
  cmd->callback([config, overrides, strict] {
    namespace data = roadfuse::data;
    roadfuse::train::RunConfig resolved = roadfuse::train::load_run_config(*config, *overrides);
    resolved.data.strict = *strict;
    roadfuse::train::check_outside_datasets(resolved.data.cache_dir, "data.cache_dir", {resolved.data.root});
    const auto start = std::chrono::steady_clock::now();
    bool built = false;
    const data::CacheView cache = data::prepare(resolved.data, &built);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::size_t originals = 0;
    for (int i = 0; i < cache.size(); ++i) originals += cache.info(i).copy == 0;
    std::printf("prepare: %s cache %s in %.1f s on %d threads\n", built ? "built" : "reused",
                cache.dir().c_str(), seconds, roadfuse::nn::num_threads());
    std::printf("prepare: %d samples (%zu source frames) of %d x %d x %d; test %zu, train %zu, val %zu,"
                " %d folds\n",
                cache.size(), originals, cache.channels(), cache.height(), cache.width(),
                cache.test().size(), cache.train().size(), cache.val().size(), cache.num_folds());
    if (static_cast<int>(originals) < data::kReferenceFrames)
      std::printf("prepare: %zu test frames of %zu: data.test_frames %d scaled by %zu/%d (docs/CONFIG.md)\n",
                  cache.splits().test.size(), cache.splits().test.size() + cache.splits().trainval.size(),
                  resolved.data.split.test_frames, cache.splits().test.size() + cache.splits().trainval.size(),
                  data::kReferenceFrames);
    std::printf("prepare: test frames listed in %s/splits.json\n", cache.dir().c_str());
  });
}};

}  // namespace
