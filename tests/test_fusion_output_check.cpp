// fusion/output_check.h: the logits of a frame must be finite and not one value over a frame with
// image and LiDAR content; the message names the frame and the first layer whose output is not
// finite (convs unfused, so a NaN a ReLU would hide is found).
#include <catch2/catch.hpp>

#include <iostream>
#include <limits>
#include <sstream>

#include "fusion/model.h"
#include "fusion/output_check.h"
#include "nn/autograd.h"
#include "nn/rng.h"

using namespace roadfuse;
using namespace roadfuse::fusion;

namespace {

ModelOptions small(bool batch_norm) {
  ModelOptions c;
  c.topology = "early";
  c.inputs = {"rgb", "adi"};
  c.depth = 2;
  c.base = 4;
  c.batch_norm = batch_norm;
  return c;
}

nn::Tensor random_input(int64_t n, int64_t h, int64_t w, uint64_t seed) {
  nn::Tensor x = nn::Tensor::empty({n, 4, h, w});
  nn::Rng rng(seed);
  for (int64_t i = 0; i < x.numel(); ++i) x.data()[i] = rng.uniform(0.0f, 1.0f);
  return x;
}

struct CerrCapture {
  std::ostringstream text;
  std::streambuf* old;
  CerrCapture() : old(std::cerr.rdbuf(text.rdbuf())) {}
  ~CerrCapture() { std::cerr.rdbuf(old); }
};

nn::Tensor parameter(FusionModel& model, const std::string& name) {
  for (auto& [n, t] : model.named_parameters())
    if (n == name) return t;
  FAIL("no parameter " << name);
  return {};
}

}  // namespace

TEST_CASE("fusion: a working model's logits pass the frame check", "[fusion][output_check]") {
  const bool batch_norm = GENERATE(false, true);
  FusionModel model(small(batch_norm));
  model.eval();
  nn::NoGradGuard no_grad;
  const nn::Tensor x = random_input(2, 12, 20, 3);
  const nn::Tensor logits = model.forward(x);
  CHECK_NOTHROW(check_frame_logits(model, x, logits, {"um_000000", "um_000001"}));
  CHECK(first_non_finite_layer(model, x).empty());
  // The checking forward computes what the plain one does.
  FusionModel same(small(batch_norm));
  same.eval();
  const nn::Tensor again = same.forward(x);
  for (int64_t i = 0; i < logits.numel(); ++i) REQUIRE(again.data()[i] == logits.data()[i]);
}

TEST_CASE("fusion: finite but impossible weights are named by frame and first non-finite layer",
          "[fusion][output_check]") {
  const bool batch_norm = GENERATE(false, true);
  FusionModel model(small(batch_norm));
  model.eval();
  nn::NoGradGuard no_grad;
  // Weights of 3e38: the first conv overflows to inf, the next makes inf - inf = NaN, and the
  // ReLUs turn those into 0, so the head's bias comes out at every pixel.
  nn::Tensor w = parameter(model, "streams.rgb_adi.enc.0.conv1.weight");
  for (int64_t i = 0; i < w.numel(); ++i) w.data()[i] = (i % 2 ? -3e38f : 3e38f);
  const nn::Tensor x = random_input(2, 12, 20, 5);
  const nn::Tensor logits = model.forward(x);
  bool all_finite = true;
  for (int64_t i = 0; i < logits.numel(); ++i) all_finite &= std::isfinite(logits.data()[i]);
  INFO("logits finite: " << all_finite);
  CHECK_THROWS_WITH(check_frame_logits(model, x, logits, {"um_000007", "um_000008"}),
                    Catch::Contains("frame um_000007") &&
                        Catch::Contains("first layer whose output is not finite is streams.rgb_adi.enc.0.conv1"));
  CHECK_THAT(first_non_finite_layer(model, x), Catch::StartsWith("streams.rgb_adi.enc.0.conv1 (Conv2d)"));
}

TEST_CASE("fusion: constant logits with every layer finite are a degenerate model: a warning, no error",
          "[fusion][output_check]") {
  FusionModel model(small(false));
  model.eval();
  nn::NoGradGuard no_grad;
  // A head without weights gives its bias everywhere, with every layer finite.
  nn::Tensor head = parameter(model, "head.weight");
  for (int64_t i = 0; i < head.numel(); ++i) head.data()[i] = 0.0f;
  nn::Tensor x = random_input(2, 12, 20, 9);
  const nn::Tensor logits = model.forward(x);
  {
    CerrCapture cerr;
    CHECK_NOTHROW(check_frame_logits(model, x, logits, {"uu_000001", "uu_000002"}));
    CHECK_THAT(cerr.text.str(), Catch::Contains("warning: frame uu_000001") && Catch::Contains("at every pixel") &&
                                    Catch::Contains("degenerate"));
  }
  // Frame 0 with a blank LiDAR channel (a missing scan) and frame 1 with a blank image: not judged.
  const int64_t plane = 12 * 20;
  for (int64_t i = 0; i < plane; ++i) x.data()[3 * plane + i] = 0.0f;
  for (int64_t c = 0; c < 3; ++c)
    for (int64_t i = 0; i < plane; ++i) x.data()[(4 + c) * plane + i] = 0.5f;
  CerrCapture cerr;
  CHECK_NOTHROW(check_frame_logits(model, x, model.forward(x), {"uu_000001", "uu_000002"}));
  CHECK(cerr.text.str().empty());
}
