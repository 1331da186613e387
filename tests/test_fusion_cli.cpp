#include <catch2/catch.hpp>

#include "tests/run_roadfuse.h"

#include <cstdio>
#include <string>

namespace {

using roadfuse::testing::Output;
using roadfuse::testing::run_roadfuse;

const std::string kConfigs = ROADFUSE_SOURCE_DIR "/configs/";

}  // namespace

TEST_CASE("fusion: roadfuse summary prints the layer table and the totals", "[fusion][cli]") {
  Output thesis = run_roadfuse("summary '" + kConfigs + "thesis/early_rgb_adi.json'");
  INFO(thesis.text);
  CHECK(thesis.status == 0);
  CHECK(thesis.text.find("early fusion of rgb+adi (4 input channels), depth 4, base 64") !=
        std::string::npos);
  CHECK(thesis.text.find("streams.rgb_adi.enc.0.conv1") != std::string::npos);
  CHECK(thesis.text.find("total: 31,032,321 parameters, 39.17 GMAC") != std::string::npos);
  CHECK(thesis.text.find("per 125x414 image (run at 128x416)") != std::string::npos);

  Output small = run_roadfuse("summary '" + kConfigs +
                     "thesis/early_rgb_adi.json' --set model.base=16 --height 128 --width 416");
  INFO(small.text);
  CHECK(small.status == 0);
  CHECK(small.text.find("total: 1,941,249 parameters") != std::string::npos);
  CHECK(small.text.find("per 128x416 image\n") != std::string::npos);
}

TEST_CASE("fusion: roadfuse summary reports config errors", "[fusion][cli]") {
  Output bad = run_roadfuse("summary '" + kConfigs + "demo/early_rgb_adi.json' --set model.topologyy=late");
  INFO(bad.text);
  CHECK(bad.status == 1);
  CHECK(bad.text.find("roadfuse: error: --set model.topologyy=late: model.topologyy: unknown key "
                      "(did you mean model.topology?)") != std::string::npos);
}

TEST_CASE("fusion: roadfuse summary of Siamese streams, and share_weights refused for one stream",
          "[fusion][cli][siamese]") {
  Output siamese = run_roadfuse("summary '" + kConfigs + "demo/cross_add_rgb_adi_siamese.json'");
  INFO(siamese.text);
  CHECK(siamese.status == 0);
  CHECK(siamese.text.find("weights shared.enc.1.conv1, shared by the 2 streams") != std::string::npos);
  CHECK(siamese.text.find("weights shared.enc.1.conv1, counted at streams.rgb.enc.1.conv1") !=
        std::string::npos);
  CHECK(siamese.text.find("weights streams.adi.stem (this stream's stem)") != std::string::npos);
  // The batch norm is per stream: 1,472 parameters per stream, listed under each stream.
  CHECK(siamese.text.find("total: 488,105 parameters") != std::string::npos);
  CHECK(siamese.text.find("shared weights: 484,856 parameters in \"shared\", run by every stream "
                          "and counted once; 288 in the per-stream stems; 2,944 in the per-stream "
                          "batch norm; 17 in the rest") != std::string::npos);
  CHECK(siamese.text.find("streams.adi.enc.1.bn1") != std::string::npos);
  CHECK(siamese.text.find("this stream's batch norm") != std::string::npos);
  Output untied = run_roadfuse("summary '" + kConfigs + "demo/cross_add_rgb_adi.json'");
  CHECK(untied.status == 0);
  CHECK(untied.text.find("shared") == std::string::npos);

  Output early = run_roadfuse("summary '" + kConfigs + "demo/early_rgb_adi.json' --set model.share_weights=true");
  INFO(early.text);
  CHECK(early.status == 1);
  CHECK(early.text.find("roadfuse: error: " + kConfigs + "demo/early_rgb_adi.json: model.share_weights: "
                        "ties the weights of several streams, but \"early\" has one stream") !=
        std::string::npos);
}
