// data.augment.corruptions / corruption_probability / modality_dropout (docs/ROBUSTNESS.md):
// typed, checked, and kept out of the cache key (the online step runs after the cache).
#include <catch2/catch.hpp>

#include <nlohmann/json.hpp>

#include <string>

#include "data/cache.h"
#include "train/core/config.h"

using namespace roadfuse;
using nlohmann::json;

namespace {

std::string error_of(const json& augment) {
  try {
    train::run_config({{"data", {{"augment", augment}}}}, "robust.json");
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("train: robust-training keys reach data.augment and stay out of the cache key",
          "[train][config][robustness]") {
  const train::RunConfig plain = train::run_config(json::object(), "plain.json");
  CHECK(plain.data.augment.corruptions.empty());
  CHECK(plain.data.augment.modality_dropout == 0.0);
  const train::RunConfig robust = train::run_config(
      {{"data", {{"augment", {{"corruptions", {"night", "camera_missing", "lidar_missing"}},
                              {"corruption_probability", 0.25},
                              {"modality_dropout", 0.1}}}}}},
      "robust.json");
  CHECK(robust.data.augment.corruptions == std::vector<std::string>{"night", "camera_missing", "lidar_missing"});
  CHECK(robust.data.augment.corruption_probability == 0.25);
  CHECK(robust.data.augment.modality_dropout == 0.1);
  CHECK(robust.json.at("data").at("augment").at("modality_dropout") == 0.1);
  CHECK(data::cache_hash(robust.data) == data::cache_hash(plain.data));
}

TEST_CASE("train: bad robust-training keys are clear errors", "[train][config][robustness]") {
  using Catch::Matchers::Contains;
  // Fog needs the calibration and beam reduction the point cloud, which the cache does not keep.
  for (const char* raw_only : {"fog", "beam_reduction", "misalignment"}) {
    INFO(raw_only);
    const std::string e = error_of({{"corruptions", {raw_only}}});
    CHECK_THAT(e, Contains("data.augment.corruptions[0]") && Contains("unknown corruption") &&
                      Contains("\"night\"") && Contains("\"lidar_missing\""));
  }
  CHECK_THAT(error_of({{"corruptions", {"night", "night"}}}), Contains("listed twice"));
  CHECK_THAT(error_of({{"modality_dropout", 1.5}}), Contains("data.augment.modality_dropout") && Contains("[0, 1]"));
  CHECK_THAT(error_of({{"corruption_probability", -0.1}}), Contains("data.augment.corruption_probability"));
}
