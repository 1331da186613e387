// libFuzzer target: the config loader (train/core/config.h) on a fixed folder layout.
//
// Input: CONFIG [NUL OVERRIDE NUL OVERRIDE ...]. CONFIG is written to <dir>/sub/run.json and
// loaded with load_run_config (or load_grid when it is a grid file) with the OVERRIDEs as
// `--set` assignments. Next to it are files it can inherit from with "base":
//   base.json          a valid partial config          (e.g. "base": "../base.json")
//   sub/parent.json    inherits ../base.json            ("base": "parent.json")
//   cyc_a.json <-> cyc_b.json, each the other's base    (a cycle: must be rejected)
//   bad.json           not JSON
// CONFIG is also validated directly with run_config (the checkpoint-metadata path).
#include <exception>
#include <vector>

#include "tests/fuzz/fuzz_common.h"
#include "train/core/config.h"

using namespace roadfuse;

namespace {

void write_layout() {
  static bool done = false;
  if (done) return;
  done = true;
  fuzz::write_input("base.json", R"({"data": {"inputs": ["rgb", "adi"], "augment": {"copies": 2}},
                                     "model": {"topology": "late", "base": 8}})");
  fuzz::write_input("sub/parent.json", R"({"base": "../base.json", "train": {"epochs": 3}})");
  fuzz::write_input("cyc_a.json", R"({"base": "cyc_b.json"})");
  fuzz::write_input("cyc_b.json", R"({"base": "cyc_a.json"})");
  fuzz::write_input("bad.json", "{\"model\": ");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  write_layout();
  const std::string_view input(reinterpret_cast<const char*>(data), size);
  const size_t cut = input.find('\0');
  const std::string_view config = input.substr(0, cut);
  std::vector<std::string> overrides;
  if (cut != std::string_view::npos) {
    std::string_view rest = input.substr(cut + 1);
    while (overrides.size() < 16) {
      const size_t next = rest.find('\0');
      overrides.emplace_back(rest.substr(0, next));
      if (next == std::string_view::npos) break;
      rest = rest.substr(next + 1);
    }
  }
  const std::string path = fuzz::write_input("sub/run.json", config);

  bool grid = false;
  try {
    const nlohmann::json document = nlohmann::json::parse(config);
    grid = train::is_grid(document);
    if (!grid) {
      const train::RunConfig direct = train::run_config(document, "fuzz");
      (void)train::run_name(direct);
    }
  } catch (const std::exception&) {
    // rejected: expected
  }
  std::vector<nlohmann::json> accepted;
  try {
    if (grid) {
      for (const train::GridRun& run : train::load_grid(path, overrides)) accepted.push_back(run.config.json);
    } else {
      const train::RunConfig resolved = train::load_run_config(path, overrides);
      (void)train::run_name(resolved);
      accepted.push_back(resolved.json);
    }
  } catch (const std::exception&) {
    return 0;  // rejected: expected
  }
  // A resolved JSON is what checkpoints record: reading it back must succeed and change nothing.
  for (const nlohmann::json& resolved : accepted) {
    try {
      if (train::run_config(resolved, "resolved").json != resolved)
        fuzz::invariant_failed("a resolved config is not a fixed point of run_config");
    } catch (const std::exception& e) {
      std::fprintf(stderr, "run_config(resolved): %s\n", e.what());
      fuzz::invariant_failed("a resolved config does not validate again");
    }
  }
  return 0;
}
