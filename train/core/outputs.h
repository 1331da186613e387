#pragma once
// Where a command may write. Every writing subcommand checks its outputs here before it writes
// anything, so the rules hold everywhere:
// - never inside a dataset it reads: <root>/training and <root>/testing of a KITTI layout root
//   (the frames, the ground truth, a cache's source) are refused whatever the options;
// - never over a file it did not make: an existing output file must be of the command's own
//   kind (an untrained checkpoint for `init`, a score JSON for `score`...), and an existing,
//   non-empty output folder must carry the marker the same command left in it
//   (<dir>/.roadfuse-output), unless the user says --force.
#include <functional>
#include <string>
#include <vector>

namespace roadfuse::train {

// The marker file of an output folder: {"command": "<name>"}.
inline constexpr char kOutputMarker[] = ".roadfuse-output";

// Throws, naming `option` and `path`, when `path` is <root>/training or <root>/testing of one of
// `dataset_roots`, or lies below one ("" roots are skipped). Paths are compared after resolving
// symbolic links and "..", so another spelling of the same folder is caught too.
void check_outside_datasets(const std::string& path, const std::string& option,
                            const std::vector<std::string>& dataset_roots);

// An output file `path` (given with `option`): outside the datasets, and either absent or of
// the command's kind (`is_own_kind(path)`), which `kind` describes ("an untrained checkpoint
// written by roadfuse init"); --force (`force`) replaces any file. A folder at `path` is always
// refused.
void check_output_file(const std::string& path, const std::string& option, const std::string& kind,
                       const std::function<bool(const std::string& path)>& is_own_kind,
                       const std::vector<std::string>& dataset_roots, bool force);

// An output folder `dir` (given with `option`) for subcommand `command`: outside the datasets,
// and absent, empty, or marked as written by `command` (or `force`). Throws naming the folder and
// one of the files it holds otherwise. Writes nothing: a command checks at its start and marks
// the folder when it first writes into it, so that a command refused in between leaves no folder.
void check_output_folder(const std::string& dir, const std::string& option, const std::string& command,
                         const std::vector<std::string>& dataset_roots, bool force);
// Creates `dir` and writes its marker naming `command`.
void mark_output_folder(const std::string& dir, const std::string& option, const std::string& command);
// check_output_folder, then mark_output_folder.
void claim_output_folder(const std::string& dir, const std::string& option, const std::string& command,
                         const std::vector<std::string>& dataset_roots, bool force);

}  // namespace roadfuse::train
