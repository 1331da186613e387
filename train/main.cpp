// The roadfuse command line: subcommands register themselves (train/cli.h).
#include <CLI/CLI.hpp>

#include <algorithm>
#include <exception>
#include <iostream>
#include <vector>

#include "nn/threads.h"
#include "train/cli.h"

namespace roadfuse::cli {

namespace {
struct Entry {
  std::string name;
  int order;
  Setup setup;
};
std::vector<Entry>& registry() {
  static std::vector<Entry> entries;
  return entries;
}
}  // namespace

Registrar::Registrar(std::string name, int order, Setup setup) {
  registry().push_back({std::move(name), order, std::move(setup)});
}

int& threads_option() {
  static int threads = 0;
  return threads;
}

}  // namespace roadfuse::cli

int main(int argc, char** argv) {
  using namespace roadfuse;
  CLI::App app{
      "roadfuse: camera + LiDAR fusion U-Nets for KITTI road segmentation, trained on the CPU.\n"
      "Example: roadfuse synth --out datasets/synth && roadfuse cv configs/demo/early_rgb_adi.json"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("roadfuse 0.1.0"));
  app.add_option("--threads", cli::threads_option(),
                 "Worker threads (default: $ROADFUSE_THREADS, else all cores)")
      ->check(CLI::NonNegativeNumber);
  auto& entries = cli::registry();
  std::stable_sort(entries.begin(), entries.end(),
                   [](const auto& a, const auto& b) { return a.order < b.order; });
  for (auto& e : entries) e.setup(app);
  app.parse_complete_callback([] { nn::set_num_threads(cli::threads_option()); });
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const cli::ExitCode& e) {
    return e.code;
  } catch (const std::exception& e) {
    std::cerr << "roadfuse: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
