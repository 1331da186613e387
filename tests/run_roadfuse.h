#pragma once
// Runs the roadfuse binary (ROADFUSE_BINARY, defined by CMakeLists.txt for every test binary) with
// one thread and returns its exit status and everything it printed, for tests of the command line.
#include <catch2/catch.hpp>

#include <sys/wait.h>

#include <cstdio>
#include <string>

namespace roadfuse::testing {

struct Output {
  int status = -1;
  std::string text;  // stdout and stderr
};

// `args` is appended to the command as is (quote paths yourself).
inline Output run_roadfuse(const std::string& args) {
  Output out;
  const std::string command = std::string("ROADFUSE_THREADS=1 '") + ROADFUSE_BINARY + "' " + args + " 2>&1";
  FILE* pipe = popen(command.c_str(), "r");
  REQUIRE(pipe != nullptr);
  char buffer[4096];
  while (std::size_t n = std::fread(buffer, 1, sizeof buffer, pipe)) out.text.append(buffer, n);
  const int raw = pclose(pipe);
  out.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  return out;
}

}  // namespace roadfuse::testing
