// The provenance record (eval/provenance.h): every field there and true. The commit is the
// source tree's, the instruction sets those of /proc/cpuinfo and of this build, the times in
// order, and the fingerprints follow what a run computes, not how it runs.
#include <catch2/catch.hpp>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <sstream>
#include <thread>
#include <unistd.h>

#include "data/fingerprint.h"
#include "data/hash.h"
#include "eval/provenance.h"
#include "nn/atomic_file.h"
#include "nn/build_info.h"
#include "nn/threads.h"

using namespace roadfuse;
namespace fs = std::filesystem;

namespace {

// The command's stdout and whether it exited 0.
std::pair<std::string, bool> run(const std::string& command) {
  std::FILE* pipe = ::popen(command.c_str(), "r");
  if (!pipe) return {"", false};
  std::string out;
  char buf[256];
  while (std::fgets(buf, sizeof buf, pipe)) out += buf;
  const int status = ::pclose(pipe);
  return {out, status == 0};
}

std::string trim(std::string s) {
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  return s;
}

// The flags line of /proc/cpuinfo, as a set.
std::set<std::string> cpuinfo_flags() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  std::set<std::string> flags;
  while (std::getline(in, line)) {
    if (line.rfind("flags", 0) != 0) continue;
    std::istringstream words(line.substr(line.find(':') + 1));
    for (std::string w; words >> w;) flags.insert(w);
    break;
  }
  return flags;
}

nlohmann::json a_config() {
  return {{"data", {{"root", "/data/kitti"}, {"cache_dir", "/tmp/cache"}, {"inputs", {"rgb", "adi"}}}},
          {"model", {{"topology", "early"}, {"base", 8}}},
          {"train", {{"lr", 0.001}, {"threads", 2}, {"epochs", 30}, {"precision", "fp32"},
                     {"log_every", 10}, {"tensorboard", true}}},
          {"eval", {{"bev", true}}}};
}

std::chrono::system_clock::time_point parse_utc(const std::string& s) {
  std::tm tm{};
  REQUIRE(::strptime(s.c_str(), "%Y-%m-%dT%H:%M:%SZ", &tm) != nullptr);
  return std::chrono::system_clock::from_time_t(::timegm(&tm));
}

}  // namespace

TEST_CASE("provenance: the commit is the source tree's HEAD", "[eval][provenance]") {
  const std::string source = ROADFUSE_SOURCE_DIR;
  const auto [head, ok] = run("git -C '" + source + "' rev-parse HEAD 2>/dev/null");
  const std::string commit = nn::git_commit();
  if (!ok) {
    WARN(source << " is no git checkout (or git is missing): the commit check is skipped");
    CHECK(commit == "unknown");
    return;
  }
  const auto [changes, status_ok] = run("git -C '" + source + "' status --porcelain --untracked-files=no");
  REQUIRE(status_ok);
  const std::string expected = trim(head) + (trim(changes).empty() ? "" : "-dirty");
  INFO("the build bakes in the commit at build time: rebuild after a commit or an edit");
  CHECK(commit == expected);
  CHECK(std::string(nn::version()) == "0.1.0");
}

TEST_CASE("provenance: the instruction sets are /proc/cpuinfo's and the build's", "[eval][provenance]") {
  const std::set<std::string> flags = cpuinfo_flags();
  if (flags.empty()) {
    WARN("no flags line in /proc/cpuinfo: the CPU check is skipped");
  } else {
    std::vector<std::string> expected;
    for (const std::string& name : nn::kernel_isa_names())
      if (flags.count(name)) expected.push_back(name);
    CHECK(nn::cpu_isa() == expected);
  }
  std::vector<std::string> compiled;
#if defined(__FMA__)
  compiled.push_back("fma");
#endif
#if defined(__AVX2__)
  compiled.push_back("avx2");
#endif
#if defined(__AVX512F__)
  compiled.push_back("avx512f");
#endif
#if defined(__AVX512BF16__)
  compiled.push_back("avx512_bf16");
#endif
  CHECK(nn::compiled_isa() == compiled);
  // This binary runs, so the CPU has everything it was compiled for.
  const std::vector<std::string> cpu = nn::cpu_isa();
  for (const std::string& name : nn::compiled_isa())
    CHECK(std::find(cpu.begin(), cpu.end(), name) != cpu.end());
#if defined(__AVX512F__)
  CHECK(nn::conv_kernels() == "direct AVX-512");
#else
  CHECK(nn::conv_kernels() == "tiled implicit GEMM");
#endif
}

TEST_CASE("provenance: the record has every field, true", "[eval][provenance]") {
  nn::set_num_threads(2);
  const auto before = std::chrono::system_clock::now();
  const eval::ProvenanceClock clock;
  std::this_thread::sleep_for(std::chrono::milliseconds(1100));
  const nlohmann::json r = clock.record(a_config(), "0123456789abcdef", 3);
  const auto after = std::chrono::system_clock::now();

  CHECK(r.at("roadfuse").at("version") == nn::version());
  CHECK(r.at("roadfuse").at("commit") == nn::git_commit());
  CHECK_THAT(r.at("compiler").get<std::string>(), Catch::StartsWith("GCC") || Catch::StartsWith("Clang"));
  CHECK(r.at("isa").at("compiled") == nn::compiled_isa());
  CHECK(r.at("isa").at("cpu") == nn::cpu_isa());
  CHECK(r.at("isa").at("conv_kernels") == nn::conv_kernels());
  CHECK(r.at("isa").at("bf16_kernels").is_boolean());
  CHECK(r.at("isa").at("eigen") == nn::eigen_simd());
  CHECK(r.at("precision") == "fp32");
  CHECK(r.at("cpu") == nn::cpu_model());
  CHECK(r.at("host") == nn::host_name());
  char host[256] = {};
  REQUIRE(::gethostname(host, sizeof host - 1) == 0);
  CHECK(r.at("host") == std::string(host));
  CHECK(r.at("threads") == 2);
  CHECK(r.at("ranks") == 3);
  CHECK(r.at("dataset_fingerprint") == "0123456789abcdef");
  CHECK(r.at("config_fingerprint") == eval::config_fingerprint(a_config()));

  // ISO 8601 UTC, in order, within the test's own clock readings; wall seconds measured.
  const std::regex iso(R"(\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}Z)");
  const std::string start = r.at("start"), end = r.at("end");
  CHECK(std::regex_match(start, iso));
  CHECK(std::regex_match(end, iso));
  CHECK(start <= end);
  CHECK(parse_utc(start) >= std::chrono::floor<std::chrono::seconds>(before));
  CHECK(parse_utc(end) <= after);
  CHECK(parse_utc(end) - parse_utc(start) >= std::chrono::seconds(1));
  const double wall = r.at("wall_seconds");
  CHECK(wall >= 1.1);
  CHECK(wall < std::chrono::duration<double>(after - before).count() + 0.01);

  // CPU model: /proc/cpuinfo's first "model name".
  const auto [model_line, ok] = run("grep -m1 '^model name' /proc/cpuinfo | sed 's/^[^:]*: *//'");
  if (ok && !trim(model_line).empty()) CHECK(r.at("cpu") == trim(model_line));

  // The Markdown block shows it in a few lines.
  const std::string md = eval::provenance_markdown(r);
  CHECK_THAT(md, Catch::StartsWith("## Provenance\n\n"));
  CHECK_THAT(md, Catch::Contains(std::string("commit ") + nn::git_commit()));
  CHECK_THAT(md, Catch::Contains("2 thread(s) x 3 rank(s) on " + nn::host_name()));
  CHECK_THAT(md, Catch::Contains(start + " to " + end));
  CHECK_THAT(md, Catch::Contains("config fingerprint " + eval::config_fingerprint(a_config())));
  CHECK_THAT(md, Catch::Contains("dataset fingerprint 0123456789abcdef"));
  CHECK(std::count(md.begin(), md.end(), '\n') <= 8);
  CHECK(eval::provenance_markdown(nullptr).empty());
  CHECK(clock.record(a_config(), "", 1).at("dataset_fingerprint").is_null());
}

TEST_CASE("provenance: the config fingerprint follows what is computed, not how", "[eval][provenance]") {
  const std::string base = eval::config_fingerprint(a_config());
  CHECK(base.size() == 16);
  for (const char* section_key : {"train.lr", "train.epochs", "model.base", "data.inputs", "eval.bev"}) {
    nlohmann::json c = a_config();
    const std::string path = section_key;
    const std::string section = path.substr(0, path.find('.')), key = path.substr(path.find('.') + 1);
    nlohmann::json& v = c[section][key];
    if (v.is_number_float()) v = v.get<double>() * 2;
    else if (v.is_number()) v = v.get<int>() + 1;
    else if (v.is_boolean()) v = !v.get<bool>();
    else v = nlohmann::json::array({"rgb"});
    INFO(path);
    CHECK(eval::config_fingerprint(c) != base);
  }
  // A new key changes it too.
  nlohmann::json added = a_config();
  added["model"]["dropout"] = 0.1;
  CHECK(eval::config_fingerprint(added) != base);
  // Threads, log lines, TensorBoard files and where data lives do not.
  nlohmann::json same = a_config();
  same["train"]["threads"] = 7;
  same["train"]["log_every"] = 1;
  same["train"]["tensorboard"] = false;
  same["data"]["root"] = "/elsewhere";
  same["data"]["cache_dir"] = "/other/cache";
  CHECK(eval::config_fingerprint(same) == base);
  // data.target "lane" is another task (the road default is not recorded: test_train_config).
  nlohmann::json lane = a_config();
  lane["data"]["target"] = "lane";
  CHECK(eval::config_fingerprint(lane) != base);
  // An ablation's runs: in order.
  nlohmann::json other = a_config();
  other["train"]["lr"] = 0.01;
  CHECK(eval::config_fingerprint(nlohmann::json::array({a_config(), other})) !=
        eval::config_fingerprint(nlohmann::json::array({other, a_config()})));
}

TEST_CASE("provenance: the dataset fingerprint covers the index and the splits, not the root",
          "[eval][provenance]") {
  const fs::path dir = fs::temp_directory_path() / ("roadfuse_test_fingerprint_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const auto write = [&](const nlohmann::json& index, const nlohmann::json& splits) {
    nn::write_file_atomic((dir / "index.json").string(), index.dump(1));
    nn::write_file_atomic((dir / "splits.json").string(), splits.dump(1));
    return data::dataset_fingerprint(dir.string());
  };
  nlohmann::json index = {{"format", 7}, {"hash", "aaaa"}, {"key", {{"root", "/data/a"}, {"height", 64.0}}},
                          {"samples", {{{"id", "um_000000"}, {"copy", 0}, {"test", false}},
                                       {{"id", "uu_000001"}, {"copy", 0}, {"test", true}}}}};
  nlohmann::json splits = {{"test", {"uu_000001"}}, {"folds", {{"um_000000"}}}};
  const std::string base = write(index, splits);
  CHECK(base.size() == 16);
  CHECK(write(index, splits) == base);
  // The same data elsewhere: another root, hence another cache folder hash.
  nlohmann::json moved = index;
  moved["key"]["root"] = "/data/b";
  moved["hash"] = "bbbb";
  CHECK(write(moved, splits) == base);
  nlohmann::json sample_changed = index;
  sample_changed["samples"][1]["test"] = false;
  CHECK(write(sample_changed, splits) != base);
  nlohmann::json key_changed = index;
  key_changed["key"]["height"] = 32.0;
  CHECK(write(key_changed, splits) != base);
  nlohmann::json splits_changed = splits;
  splits_changed["folds"] = {{"uu_000001"}};
  CHECK(write(index, splits_changed) != base);
  // A missing file is an error naming it.
  fs::remove(dir / "splits.json");
  REQUIRE_THROWS_WITH(data::dataset_fingerprint(dir.string()), Catch::Contains((dir / "splits.json").string()));
  fs::remove_all(dir);
}

TEST_CASE("provenance: a report over several datasets records one fingerprint", "[eval][provenance]") {
  // The same dataset throughout: its fingerprint.
  CHECK(eval::combined_fingerprint({"00aa", "00aa", "00aa"}) == "00aa");
  CHECK(eval::combined_fingerprint({}).empty());
  // Several: the FNV-1a 64 of the distinct ones in order, so the order matters and repeats do not.
  const std::string two = eval::combined_fingerprint({"00aa", "11bb"});
  CHECK(two == data::hex64(data::fnv1a64("00aa,11bb,")));
  CHECK(two.size() == 16);
  CHECK(eval::combined_fingerprint({"00aa", "11bb", "00aa", "11bb"}) == two);
  CHECK(eval::combined_fingerprint({"11bb", "00aa"}) != two);
  // A run without one ("") still counts as another dataset.
  CHECK(eval::combined_fingerprint({"00aa", ""}) != "00aa");
}
