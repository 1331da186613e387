#pragma once
// Shared by the libFuzzer targets in tests/fuzz/ (docs/RELIABILITY.md).
//
// The contract every target checks: a reader either returns a value or throws a std::exception
// (an expected rejection of bad input). Anything else is a finding: a crash, a sanitizer report,
// an uncaught non-std exception (std::terminate -> abort), a timeout or an out-of-memory.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

namespace roadfuse::fuzz {

// A folder of this process's own (libFuzzer -fork/-jobs runs several processes at once),
// removed at exit.
inline const std::filesystem::path& scratch_dir() {
  static const std::filesystem::path dir = [] {
    std::filesystem::path d = std::filesystem::temp_directory_path() /
                              ("roadfuse_fuzz_" + std::to_string(::getpid()));
    std::filesystem::create_directories(d);
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(scratch_dir(), ec);
    });
    return d;
  }();
  return dir;
}

// Writes `bytes` to scratch_dir()/name (replacing it) and returns the path: the readers under
// test take a path.
inline std::string write_input(const std::string& name, std::string_view bytes) {
  const std::filesystem::path path = scratch_dir() / name;
  std::filesystem::create_directories(path.parent_path());
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  out.close();
  if (!out) {
    std::fprintf(stderr, "fuzz: cannot write %s\n", path.c_str());
    std::abort();
  }
  return path.string();
}

// A broken invariant on accepted input: report and abort, which libFuzzer records as a crash.
[[noreturn]] inline void invariant_failed(const char* what) {
  std::fprintf(stderr, "fuzz: invariant failed: %s\n", what);
  std::abort();
}

// The contract checks abort (a finding) unless ROADFUSE_FUZZ_STRICT=0, which only counts them:
// for fuzzing on while a reported violation (tests/fuzz/known_findings.txt) is being fixed.
inline bool strict() {
  static const bool on = [] {
    const char* v = std::getenv("ROADFUSE_FUZZ_STRICT");
    return v == nullptr || std::string(v) != "0";
  }();
  return on;
}

inline void known_violation(const char* what) {
  if (strict()) invariant_failed(what);
  static int reported = 0;
  if (reported++ < 3) std::fprintf(stderr, "fuzz: known violation (not strict): %s\n", what);
}

}  // namespace roadfuse::fuzz
