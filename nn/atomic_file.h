#pragma once
// Atomic file writes: the bytes go to "<path>.tmp.<pid>", are fsynced, then renamed over
// <path>, so a crash or a full disk never leaves a half-written checkpoint or report.
//
// A kill between the temp file's creation and the rename leaves "<path>.tmp.<pid>" behind;
// remove_stale_temp_files clears those on the next run.
//
// Crash tests: with ROADFUSE_FAULT_AT=K in the environment, the K-th fault point of the process
// ends it at once with _exit(137), as a kill -9 would at that moment (a line on stderr names the
// point). The fault points follow every change these functions make on disk: in
// write_file_atomic the temp file created, its bytes written, the rename done; in remove_file
// the file removed. So K = 1, 2, ... visits every on-disk state a kill can leave.
// ROADFUSE_FAULT_TRACE=1 prints every fault point ("roadfuse: fault point K: after renaming to
// PATH") to stderr without killing: the list of points a test may choose from.
#include <functional>
#include <string>
#include <string_view>

namespace roadfuse::nn {

// Throws std::runtime_error naming the path and the OS error on any failure;
// the temp file is removed and an existing <path> is left untouched.
void write_file_atomic(const std::string& path, std::string_view bytes);

// Reads a whole file; throws std::runtime_error naming the path if it cannot (a directory is
// "<path>: is a directory", not an empty file).
std::string read_file(const std::string& path);

// Removes a file; a file that is already gone is no error. Throws naming the path otherwise.
void remove_file(const std::string& path);

// Removes the "<name>.tmp.<pid>" files in `dir` (not below it) that write_file_atomic left when
// its process died: those whose <name> `ours` accepts and whose pid is not a running process.
// Returns how many were removed; a folder that does not exist has none.
int remove_stale_temp_files(const std::string& dir,
                            const std::function<bool(const std::string& name)>& ours);

}  // namespace roadfuse::nn
