#pragma once
// Atomic file writes: the bytes go to "<path>.tmp.<pid>", are fsynced, then renamed over
// <path>, so a crash or a full disk never leaves a half-written checkpoint or report.
#include <string>
#include <string_view>

namespace roadfuse::nn {

// Throws std::runtime_error naming the path and the OS error on any failure;
// the temp file is removed and an existing <path> is left untouched.
void write_file_atomic(const std::string& path, std::string_view bytes);

// Reads a whole file; throws std::runtime_error naming the path if it cannot.
std::string read_file(const std::string& path);

}  // namespace roadfuse::nn
