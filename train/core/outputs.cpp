// Where a command may write (train/core/outputs.h).
#include "train/core/outputs.h"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <stdexcept>
#include <system_error>

#include "nn/atomic_file.h"

namespace roadfuse::train {

namespace fs = std::filesystem;

namespace {

// Absolute, symbolic links and ".." resolved as far as the path exists, without a trailing "/".
fs::path resolved(const std::string& path) {
  std::error_code ec;
  fs::path p = fs::weakly_canonical(fs::absolute(path), ec);
  if (ec) p = fs::absolute(path).lexically_normal();
  if (!p.has_filename() && p.has_parent_path()) p = p.parent_path();
  return p;
}

bool is_within(const fs::path& inner, const fs::path& outer) {
  auto i = inner.begin();
  for (auto o = outer.begin(); o != outer.end(); ++o, ++i)
    if (i == inner.end() || *i != *o) return false;
  return true;
}

std::string marker_command(const fs::path& dir) {
  try {
    return nlohmann::json::parse(nn::read_file((dir / kOutputMarker).string())).value("command", std::string());
  } catch (const std::exception&) {
    return "";
  }
}

}  // namespace

void check_outside_datasets(const std::string& path, const std::string& option,
                            const std::vector<std::string>& dataset_roots) {
  const fs::path target = resolved(path);
  for (const std::string& root : dataset_roots) {
    if (root.empty()) continue;
    for (const char* split : {"training", "testing"}) {
      const fs::path data = resolved((fs::path(root) / split).string());
      if (is_within(target, data))
        throw std::runtime_error(option + " " + path + ": is inside the dataset " + data.string() +
                                 ", which this command reads; roadfuse never writes into a dataset: "
                                 "choose an output outside " + root + "/training and " + root + "/testing");
    }
  }
}

void check_output_file(const std::string& path, const std::string& option, const std::string& kind,
                       const std::function<bool(const std::string& path)>& is_own_kind,
                       const std::vector<std::string>& dataset_roots, bool force) {
  check_outside_datasets(path, option, dataset_roots);
  std::error_code ec;
  const fs::file_status status = fs::status(path, ec);
  if (!fs::exists(status)) return;
  if (fs::is_directory(status))
    throw std::runtime_error(option + " " + path + ": is a folder; give the file to write");
  if (force || is_own_kind(path)) return;
  throw std::runtime_error(option + " " + path + ": exists and is not " + kind +
                           "; it would be replaced: choose another " + option + ", or add --force to replace it");
}

void check_output_folder(const std::string& dir, const std::string& option, const std::string& command,
                         const std::vector<std::string>& dataset_roots, bool force) {
  check_outside_datasets(dir, option, dataset_roots);
  std::error_code ec;
  const fs::file_status status = fs::status(dir, ec);
  if (fs::exists(status)) {
    if (!fs::is_directory(status))
      throw std::runtime_error(option + " " + dir + ": is a file, not a folder");
    if (!force && marker_command(dir) != command) {
      for (const fs::directory_entry& entry : fs::directory_iterator(dir, ec)) {
        const std::string name = entry.path().filename().string();
        throw std::runtime_error(option + " " + dir + ": holds files that roadfuse " + command +
                                 " did not write (" + name + "), which it could replace: choose an "
                                 "empty or new folder, or add --force to write into this one");
      }
    }
  }
}

void mark_output_folder(const std::string& dir, const std::string& option, const std::string& command) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (!fs::is_directory(dir))
    throw std::runtime_error(option + " " + dir + ": cannot create the output folder: " + ec.message());
  if (marker_command(dir) != command)
    nn::write_file_atomic((fs::path(dir) / kOutputMarker).string(),
                          nlohmann::json{{"command", command}}.dump() + "\n");
}

void claim_output_folder(const std::string& dir, const std::string& option, const std::string& command,
                         const std::vector<std::string>& dataset_roots, bool force) {
  check_output_folder(dir, option, command, dataset_roots, force);
  mark_output_folder(dir, option, command);
}

}  // namespace roadfuse::train
