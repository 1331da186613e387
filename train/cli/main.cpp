// The roadfuse command line: subcommands register themselves (train/cli/cli.h).
#include <CLI/CLI.hpp>

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <exception>
#include <iostream>
#include <vector>

#include "nn/allocator.h"
#include "nn/threads.h"
#include "train/cli/cli.h"
#include "train/cli/options.h"
#include "train/runs/distributed.h"

namespace roadfuse::cli {

namespace {
struct Entry {
  std::string name;
  int order;
  Mpi mpi;
  Setup setup;
};
std::vector<Entry>& registry() {
  static std::vector<Entry> entries;
  return entries;
}
}  // namespace

Registrar::Registrar(std::string name, int order, Mpi mpi, Setup setup) {
  registry().push_back({std::move(name), order, mpi, std::move(setup)});
}

namespace {

// Under MPI, several ranks share a host: by default each takes its share of the cores, unless
// --threads or $ROADFUSE_THREADS says otherwise. Without MPI: set_num_threads as always.
void apply_threads() {
  nn::set_num_threads(threads_option() != 0 ? threads_option() : train::default_threads_per_rank());
}

// Under mpirun, a subcommand registered as Mpi::one_process would have every rank write the same files.
void check_runs_under_mpi(const CLI::App& app) {
  if (train::world().size() <= 1) return;
  std::string ranked;
  for (const Entry& e : registry())
    if (e.mpi == Mpi::ranks) ranked += (ranked.empty() ? "" : ", ") + e.name;
  for (const CLI::App* sub : app.get_subcommands()) {
    const std::string name = sub->get_name();
    for (const Entry& e : registry())
      if (e.name == name && e.mpi == Mpi::one_process)
        throw std::runtime_error("roadfuse " + name + " runs as one process: start it without mpirun (under MPI, " +
                                 ranked + " spread over the ranks)");
  }
}

// OpenMP threads that spin while they wait take a core from whatever else runs on it: beside
// another fold, an MPI rank or any busy process, a 2-thread training step went slower than one
// thread (bench/shared_machine.sh). So roadfuse waits passively unless $OMP_WAIT_POLICY says
// otherwise. libgomp reads the variable once, when it is loaded, so the process sets it and
// starts itself again; if that fails it runs on with libgomp's default. A value libgomp does not
// take (it reads ACTIVE or PASSIVE in any case, spaces around allowed) would leave libgomp's
// default in force while --version showed the value: it is replaced by PASSIVE, with a warning.
bool valid_wait_policy(std::string value) {
  const auto space = [](char c) { return c == ' ' || c == '\t'; };
  while (!value.empty() && space(value.back())) value.pop_back();
  std::size_t first = 0;
  while (first < value.size() && space(value[first])) ++first;
  value = value.substr(first);
  for (char& c : value) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return value == "ACTIVE" || value == "PASSIVE";
}

void prefer_passive_waiting(char** argv) {
  if (const char* policy = std::getenv("OMP_WAIT_POLICY"); policy != nullptr) {
    if (valid_wait_policy(policy)) return;
    std::cerr << "roadfuse: warning: OMP_WAIT_POLICY=" << policy
              << " is neither ACTIVE nor PASSIVE, which OpenMP would ignore; waiting passively (PASSIVE)\n";
  }
  if (setenv("OMP_WAIT_POLICY", "PASSIVE", 1) != 0) return;
  execv("/proc/self/exe", argv);
  unsetenv("OMP_WAIT_POLICY");  // not restarted: say so in --version
}

std::string version_text() {
  const char* policy = std::getenv("OMP_WAIT_POLICY");
  return std::string("roadfuse 0.1.0\nOpenMP wait policy: ") +
         (policy ? policy : "libgomp's default (spin, then sleep)");
}

}  // namespace

}  // namespace roadfuse::cli

int main(int argc, char** argv) {
  using namespace roadfuse;
  cli::prefer_passive_waiting(argv);
  nn::keep_freed_memory();  // the data path's frame buffers are reused, not page-faulted anew
  // MPI starts only when a launcher started us (train/runs/distributed.h); a plain run is unchanged.
  train::MpiSession mpi(argc, argv);
  CLI::App app{
      "roadfuse: camera + LiDAR fusion U-Nets for KITTI road segmentation, trained on the CPU.\n"
      "Example: roadfuse synth --out datasets/synth && roadfuse cv configs/demo/early_rgb_adi.json"};
  app.require_subcommand(1);
  app.set_version_flag("--version", cli::version_text());
  cli::add_global_options(&app);
  auto& entries = cli::registry();
  std::stable_sort(entries.begin(), entries.end(),
                   [](const auto& a, const auto& b) { return a.order < b.order; });
  for (auto& e : entries) e.setup(app);
  // Global options before or after the subcommand, and in each one's --help.
  for (CLI::App* sub : app.get_subcommands({})) cli::add_global_options(sub);
  app.parse_complete_callback([&app] {
    cli::apply_threads();
    cli::check_runs_under_mpi(app);
  });
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // No subcommand recognised (none given, or a misspelt one): say which ones there are.
    if (e.get_exit_code() != 0 && app.get_subcommands().empty()) {
      std::string names;
      for (const CLI::App* sub : app.get_subcommands({})) names += (names.empty() ? "" : ", ") + sub->get_name();
      // The first word that is neither an option nor --threads' value is the misspelt subcommand.
      std::string word;
      for (int i = 1; i < argc && word.empty(); ++i) {
        const std::string arg = argv[i];
        if (arg == "--threads") ++i;
        else if (!arg.empty() && arg[0] != '-') word = arg;
      }
      std::cerr << "roadfuse: error: "
                << (word.empty() ? std::string(e.what()) : "unknown subcommand '" + word + "'") << "\n"
                << "roadfuse: the subcommands are " << names << " (roadfuse SUBCOMMAND --help)\n";
      return e.get_exit_code();
    }
    return app.exit(e);
  } catch (const cli::ExitCode& e) {
    return e.code;
  } catch (const std::exception& e) {
    std::cerr << "roadfuse: error: " << train::rank_prefix() << e.what() << "\n";
    // Other ranks may be waiting for this one in a collective: end the whole job.
    if (train::world().size() > 1) train::abort_job(1);
    return 1;
  }
  return 0;
}
