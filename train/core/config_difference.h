#pragma once
// Where two configs differ, named by the first key, for the "same run?" checks of a run folder
// (train/runs/runs.h) and the architecture check of a checkpoint (train/core/checkpoint_io.h).
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace roadfuse::train {

// The first key where two config sections differ, as "data.a.b: X there, Y now" (or "absent
// there" / "absent now"), written to `out`; `out` stays "" when they agree, and a walk that finds
// `out` already set does nothing. Objects are compared key by key (the keys of `now` first, in
// order), arrays and other values whole; the keys in `ignored` (full paths such as "data.root")
// are left out. `path` names `there` and `now` ("data").
void first_difference(const nlohmann::json& there, const nlohmann::json& now, const std::string& path,
                      const std::vector<std::string>& ignored, std::string& out);

}  // namespace roadfuse::train
