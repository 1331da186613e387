#include "nn/atomic_file.h"

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace roadfuse::nn {

namespace {

[[noreturn]] void fail(const std::string& what, const std::string& path, int err) {
  throw std::runtime_error(path + ": " + what + ": " + std::strerror(err));
}

constexpr char kTempInfix[] = ".tmp.";

// ROADFUSE_FAULT_AT (see the header): 0 when unset or not a positive number.
long fault_target() {
  static const long target = [] {
    const char* s = std::getenv("ROADFUSE_FAULT_AT");
    if (!s || !*s) return 0L;
    char* end = nullptr;
    const long k = std::strtol(s, &end, 10);
    return *end == '\0' && k > 0 ? k : 0L;
  }();
  return target;
}

bool fault_trace() {
  static const bool trace = [] {
    const char* s = std::getenv("ROADFUSE_FAULT_TRACE");
    return s && *s && std::string(s) != "0";
  }();
  return trace;
}

void fault_point(const char* what, const std::string& path) {
  const long target = fault_target();
  const bool trace = fault_trace();
  if (target == 0 && !trace) return;
  static std::atomic<long> count{0};
  const long k = ++count;
  if (k != target && !trace) return;
  const std::string line = "roadfuse: fault point " + std::to_string(k) + ": after " + what + " " +
                           path + (k == target ? " (ROADFUSE_FAULT_AT: killed)" : "") + "\n";
  [[maybe_unused]] const ssize_t n = ::write(STDERR_FILENO, line.data(), line.size());
  if (k == target) ::_exit(137);
}

}  // namespace

void write_file_atomic(const std::string& path, std::string_view bytes) {
  const std::string tmp = path + kTempInfix + std::to_string(::getpid());
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) fail("cannot create file", tmp, errno);
  fault_point("creating", tmp);
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      ::close(fd);
      ::unlink(tmp.c_str());
      fail("write failed", path, err);
    }
    done += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) {
    const int err = errno;
    ::close(fd);
    ::unlink(tmp.c_str());
    fail("fsync failed", path, err);
  }
  if (::close(fd) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    fail("close failed", path, err);
  }
  fault_point("writing", tmp);
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    fail("rename failed", path, err);
  }
  fault_point("renaming to", path);
}

std::string read_file(const std::string& path) {
  // An ifstream opens a directory and reads it as empty: say what it is instead.
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))
    throw std::runtime_error(path + ": is a directory, expected a file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot open for reading: " + std::strerror(errno));
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw std::runtime_error(path + ": read failed");
  return ss.str();
}

void remove_file(const std::string& path) {
  if (::unlink(path.c_str()) != 0) {
    if (errno == ENOENT) return;
    fail("cannot remove", path, errno);
  }
  fault_point("removing", path);
}

int remove_stale_temp_files(const std::string& dir,
                            const std::function<bool(const std::string& name)>& ours) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::directory_iterator it(dir, ec);
  if (ec) return 0;
  int removed = 0;
  for (const fs::directory_entry& entry : it) {
    const std::string file = entry.path().filename().string();
    const std::size_t infix = file.rfind(kTempInfix);
    if (infix == std::string::npos || infix == 0) continue;
    const std::string digits = file.substr(infix + std::strlen(kTempInfix));
    if (digits.empty() || digits.size() > 9 ||
        digits.find_first_not_of("0123456789") != std::string::npos)
      continue;
    const pid_t pid = static_cast<pid_t>(std::stol(digits));
    if (!ours(file.substr(0, infix))) continue;
    // A live process (ours or another's) may be about to rename it; only the dead leave litter.
    if (pid == ::getpid() || ::kill(pid, 0) == 0 || errno != ESRCH) continue;
    if (!entry.is_regular_file(ec)) continue;
    remove_file(entry.path().string());
    ++removed;
  }
  return removed;
}

}  // namespace roadfuse::nn
