#include <catch2/catch.hpp>

#include <cmath>
#include <cstdlib>
#include <string>
#include <string_view>
#include <vector>

#include "fusion/model.h"
#include "fusion/summary.h"
#include "nn/autograd.h"
#include "nn/observer.h"
#include "nn/ops.h"
#include "nn/rng.h"
#include "nn/threads.h"
#include "tests/gradcheck.h"
#include "tests/test_helpers.h"

using namespace roadfuse;
using namespace roadfuse::fusion;
using roadfuse::test::max_abs_diff;
using roadfuse::test::random_tensor;

namespace {

// These models are tiny, so OpenMP's thread start-up and contention on a busy machine cost more
// than they save: run single-threaded unless ROADFUSE_THREADS asks otherwise.
[[maybe_unused]] const bool kSingleThreaded = [] {
  if (!std::getenv("ROADFUSE_THREADS")) nn::set_num_threads(1);
  return true;
}();

ModelOptions make_config(const std::string& topology, const std::vector<std::string>& inputs,
                         int base = 2, int depth = 4, bool batch_norm = false,
                         std::vector<int> skip_routing = {}) {
  ModelOptions c;
  c.inputs = inputs;
  c.topology = topology;
  c.base = base;
  c.depth = depth;
  c.batch_norm = batch_norm;
  c.skip_routing = std::move(skip_routing);
  return c;
}

// Adds noise to channels [begin, end) of a copy of x.
nn::Tensor perturb_channels(const nn::Tensor& x, int64_t begin, int64_t end) {
  nn::Tensor y = x.clone();
  nn::Rng rng(99);
  const int64_t n = x.size(0), c = x.size(1), hw = x.size(2) * x.size(3);
  for (int64_t i = 0; i < n; ++i)
    for (int64_t ch = begin; ch < end; ++ch)
      for (int64_t p = 0; p < hw; ++p) y.data()[(i * c + ch) * hw + p] += rng.uniform(0.5f, 1.0f);
  return y;
}

// The shape of one state_dict entry, which must exist once.
template <class StateDict>
nn::Shape shape_of(const StateDict& state, const std::string& name) {
  INFO(name);
  REQUIRE(state.count(name) == 1);
  return state.at(name).shape();
}

const std::vector<std::pair<std::string, std::vector<std::string>>> kTopologies = {
    {"single", {"rgb"}},
    {"early", {"rgb", "adi"}},
    {"late", {"rgb", "alt"}},
    {"cross", {"rgb", "adi"}},
    {"cross", {"rgb", "adi", "alt"}},
    {"cross_add", {"adi", "alt"}},
    {"attention", {"rgb", "adi"}},
    {"attention", {"rgb", "adi", "alt"}},
};

}  // namespace

TEST_CASE("fusion: every topology maps [N,C,H,W] to [N,1,H,W] at any size", "[fusion][model]") {
  nn::NoGradGuard no_grad;
  for (const auto& [topology, inputs] : kTopologies) {
    FusionModel model(make_config(topology, inputs));
    for (auto [h, w] : std::vector<std::pair<int, int>>{{125, 414}, {128, 416}, {37, 61}, {16, 16}}) {
      INFO(topology << " " << h << "x" << w);
      nn::Tensor x = random_tensor({2, model.input_channels(), h, w}, 1);
      nn::Tensor y = model.forward(x);
      CHECK(y.shape() == nn::Shape{2, 1, h, w});
      int64_t finite = 0;
      for (int64_t i = 0; i < y.numel(); ++i) finite += std::isfinite(y.data()[i]) ? 1 : 0;
      CHECK(finite == y.numel());
    }
  }
}

TEST_CASE("fusion: input channels and stream names follow data.inputs", "[fusion][model]") {
  FusionModel early(make_config("early", {"rgb", "adi", "alt"}));
  CHECK(early.input_channels() == 5);
  CHECK(early.modalities() == std::vector<std::string>{"rgb", "adi", "alt"});
  REQUIRE(early.plan().streams.size() == 1);
  CHECK(early.plan().streams[0].name == "rgb_adi_alt");
  CHECK(early.streams()[0]->options().in_channels == 5);

  FusionModel cross(make_config("cross", {"alt", "rgb", "intensity"}));
  CHECK(cross.input_channels() == 5);
  const auto& s = cross.plan().streams;
  REQUIRE(s.size() == 3);
  CHECK(s[0].name == "alt");
  CHECK(s[0].channel_begin == 0);
  CHECK(s[0].channel_end == 1);
  CHECK(s[1].channel_begin == 1);
  CHECK(s[1].channel_end == 4);
  CHECK(s[2].channel_begin == 4);
  // Default rotation i -> (i + 1) mod N.
  CHECK(s[0].skip_source == 1);
  CHECK(s[1].skip_source == 2);
  CHECK(s[2].skip_source == 0);
  FusionModel late(make_config("late", {"alt", "rgb"}));
  CHECK(late.plan().streams[0].skip_source == 0);
  CHECK(late.plan().streams[1].skip_source == 1);

  nn::Tensor wrong = random_tensor({1, 4, 16, 16}, 2);
  std::string message;
  try {
    cross.forward(wrong);
  } catch (const std::exception& e) {
    message = e.what();
  }
  CHECK(message == "FusionModel: expected input [N, 5, H, W] (alt+rgb+intensity), got [1, 4, 16, 16]");
}

TEST_CASE("fusion: parameters are named like a PyTorch module tree", "[fusion][model]") {
  FusionModel model(make_config("cross", {"rgb", "adi"}, 8, 4, true));
  auto state = model.state_dict();
  auto shape = [&](const std::string& name) { return shape_of(state, name); };
  CHECK(shape("streams.rgb.enc.0.conv1.weight") == nn::Shape{8, 3, 3, 3});
  CHECK(shape("streams.adi.enc.0.conv1.weight") == nn::Shape{8, 1, 3, 3});
  CHECK(shape("streams.rgb.enc.0.bn1.weight") == nn::Shape{8});
  CHECK(shape("streams.rgb.enc.0.bn2.running_var") == nn::Shape{8});
  CHECK(shape("streams.rgb.enc.3.conv2.weight") == nn::Shape{64, 64, 3, 3});
  CHECK(shape("streams.rgb.bottleneck.conv1.weight") == nn::Shape{128, 64, 3, 3});
  CHECK(shape("streams.rgb.dec.0.up.weight") == nn::Shape{128, 64, 2, 2});  // IOHW
  CHECK(shape("streams.rgb.dec.0.up.bias") == nn::Shape{64});
  CHECK(shape("streams.rgb.dec.0.conv1.weight") == nn::Shape{64, 128, 3, 3});
  CHECK(shape("streams.rgb.dec.3.conv2.weight") == nn::Shape{8, 8, 3, 3});
  CHECK(shape("head.weight") == nn::Shape{1, 16, 1, 1});  // two streams' last maps
  CHECK(shape("head.bias") == nn::Shape{1});
  // With batch norm the convs before it carry no bias.
  CHECK(state.count("streams.rgb.enc.0.conv1.bias") == 0);

  FusionModel plain(make_config("single", {"rgb"}, 8));
  auto p = plain.state_dict();
  CHECK(p.count("streams.rgb.enc.0.conv1.bias") == 1);
  CHECK(p.count("streams.rgb.enc.0.bn1.weight") == 0);
  CHECK(plain.named_parameters().front().first == "streams.rgb.enc.0.conv1.weight");
  CHECK(plain.named_parameters().back().first == "head.bias");
}

TEST_CASE("fusion: the U-Net matches the PyTorch parameter counts", "[fusion][model][summary]") {
  // Single stream on 4 channels (early rgb+adi): 31,032,321 at base 64, 1,941,249 at base 16.
  FusionModel base64(make_config("early", {"rgb", "adi"}, 64));
  CHECK(base64.parameter_count() == 31032321);
  Summary s = summarize(base64, 128, 416);
  CHECK(s.total_params == 31032321);
  CHECK(std::round(s.total_macs / 1e7) / 100 == Approx(39.17));
  CHECK(format_summary(s).find("31,032,321 parameters, 39.17 GMAC") != std::string::npos);
  // 125x414 runs padded to 128x416: the same MACs.
  Summary thesis = summarize(base64, 125, 414);
  CHECK(thesis.total_macs == s.total_macs);
  CHECK(thesis.padded_height == 128);
  CHECK(thesis.padded_width == 416);

  FusionModel base16(make_config("early", {"rgb", "adi"}, 16));
  CHECK(base16.parameter_count() == 1941249);
  CHECK(summarize(base16, 128, 416).total_params == 1941249);
}

TEST_CASE("fusion: padded inputs are cropped back", "[fusion][model]") {
  nn::NoGradGuard no_grad;
  for (const std::string mode : {"replicate", "zeros", "reflect"}) {
    ModelOptions c = make_config("early", {"rgb", "adi"});
    nn::PadMode pad = mode == "zeros" ? nn::PadMode::Zeros
                      : mode == "reflect" ? nn::PadMode::Reflect
                                          : nn::PadMode::Replicate;
    c.padding = padding_mode(mode);
    FusionModel model(c);
    nn::Tensor x = random_tensor({1, 4, 29, 45}, 3);
    nn::Tensor padded = nn::pad2d(x, 0, 3, 0, 3, pad);  // to 32x48
    nn::Tensor full = model.forward(padded);
    nn::Tensor expected = nn::crop2d(full, 0, 0, 29, 45);
    INFO(mode);
    CHECK(max_abs_diff(model.forward(x), expected) == 0.0);
  }
}

TEST_CASE("fusion: cross fusion routes the other stream's skips, late fusion does not",
          "[fusion][model]") {
  nn::NoGradGuard no_grad;
  nn::Tensor x = random_tensor({1, 4, 32, 48}, 4);
  nn::Tensor x_rgb_changed = perturb_channels(x, 0, 3);  // only stream rgb's input
  for (const std::string topology : {"late", "cross", "cross_add"}) {
    INFO(topology);
    FusionModel model(make_config(topology, {"rgb", "adi"}, 8));
    auto a = model.forward_trace(x).activations;
    auto b = model.forward_trace(x_rgb_changed).activations;
    // The adi encoder never sees rgb.
    for (int l = 0; l < 4; ++l)
      CHECK(max_abs_diff(a["streams.adi.enc." + std::to_string(l)],
                         b["streams.adi.enc." + std::to_string(l)]) == 0.0);
    CHECK(max_abs_diff(a["streams.adi.bottleneck"], b["streams.adi.bottleneck"]) == 0.0);
    // (In cross fusion rgb's input reaches its own decoder only through the bottleneck,
    // where the change is tiny at initialisation, so this is checked for late fusion only.)
    if (topology == "late") CHECK(max_abs_diff(a["streams.rgb.dec.3"], b["streams.rgb.dec.3"]) > 1e-6);
    for (int block = 0; block < 4; ++block) {
      double d = max_abs_diff(a["streams.adi.dec." + std::to_string(block)],
                              b["streams.adi.dec." + std::to_string(block)]);
      if (topology == "late")
        CHECK(d == 0.0);
      else
        CHECK(d > 1e-6);  // rgb's skips reach adi's decoder
    }
    CHECK(max_abs_diff(a["logits"], b["logits"]) > 1e-6);
  }
}

TEST_CASE("fusion: three-stream cross fusion follows the skip routing", "[fusion][model]") {
  nn::NoGradGuard no_grad;
  // Inputs rgb(0..3), adi(3), alt(4). Perturb adi (stream 1) only.
  nn::Tensor x = random_tensor({1, 5, 16, 32}, 5);
  nn::Tensor y = perturb_channels(x, 3, 4);
  auto changed = [&](FusionModel& model, const std::string& stream) {
    auto a = model.forward_trace(x).activations;
    auto b = model.forward_trace(y).activations;
    return max_abs_diff(a["streams." + stream + ".dec.3"], b["streams." + stream + ".dec.3"]) > 0.0;
  };
  // Default rotation: rgb <- adi, adi <- alt, alt <- rgb.
  FusionModel rotation(make_config("cross", {"rgb", "adi", "alt"}, 8));
  CHECK(changed(rotation, "rgb"));
  CHECK(changed(rotation, "adi"));
  CHECK_FALSE(changed(rotation, "alt"));
  // Routing [2, 0, 1]: rgb <- alt, adi <- rgb, alt <- adi.
  FusionModel custom(make_config("cross", {"rgb", "adi", "alt"}, 8, 4, false, {2, 0, 1}));
  CHECK_FALSE(changed(custom, "rgb"));
  CHECK(changed(custom, "alt"));
}

TEST_CASE("fusion: gradients reach every parameter of every stream", "[fusion][model]") {
  for (bool batch_norm : {false, true}) {
    for (const auto& [topology, inputs] : kTopologies) {
      INFO(topology << (batch_norm ? " with batch norm" : ""));
      // Narrow streams (base 2) can start with every ReLU of a layer dead; base 8 does not. The
      // attention gates' squeeze-and-excitation has C/4 hidden units: base 16 gives 4 at level 0.
      ModelOptions c = make_config(topology, inputs, topology == "attention" ? 16 : 8, 3, batch_norm);
      c.dropout = 0.2;
      FusionModel model(c);
      model.train();
      nn::Tensor x = random_tensor({2, model.input_channels(), 20, 28}, 6);
      nn::Tensor target = nn::Tensor::zeros({2, 1, 20, 28});
      for (int64_t i = 0; i < target.numel(); i += 3) target.data()[i] = 1.0f;
      nn::Tensor loss = nn::binary_cross_entropy_with_logits(model.forward(x), target);
      loss.backward();
      for (auto& [name, p] : model.named_parameters()) {
        INFO(name);
        REQUIRE(p.has_grad());
        bool nonzero = false;
        for (int64_t i = 0; i < p.numel(); ++i) nonzero |= p.grad()[i] != 0.0f;
        CHECK(nonzero);
      }
      model.zero_grad();
    }
  }
}

TEST_CASE("fusion: the same seed builds the same weights", "[fusion][model]") {
  ModelOptions c = make_config("late", {"rgb", "adi"});
  FusionModel a(c), b(c);
  c.seed = 1;
  FusionModel other(c);
  auto sa = a.state_dict(), sb = b.state_dict(), so = other.state_dict();
  bool any_different = false;
  for (auto& [name, t] : sa) {
    CHECK(max_abs_diff(t, sb.at(name)) == 0.0);
    if (t.numel() > 1 && max_abs_diff(t, so.at(name)) > 0) any_different = true;
  }
  CHECK(any_different);
  // Dropout draws do not shift the initial weights.
  ModelOptions with_dropout = make_config("late", {"rgb", "adi"});
  with_dropout.dropout = 0.5;
  FusionModel d(with_dropout);
  for (auto& [name, t] : d.state_dict()) CHECK(max_abs_diff(t, sa.at(name)) == 0.0);
}

TEST_CASE("fusion: an observed forward reports its layers and computes the same logits",
          "[fusion][model]") {
  struct Recorder : nn::ForwardObserver {
    std::vector<std::string> layers, modules;
    void layer(const std::string& path, std::string_view type, const nn::Tensor& output,
               int64_t params, int64_t macs, std::string_view note) override {
      layers.push_back(path + " " + std::string(type) + " " + nn::shape_str(output.shape()));
    }
    void module_output(const std::string& path, const nn::Tensor& output) override {
      modules.push_back(path);
    }
  };
  nn::NoGradGuard no_grad;
  FusionModel model(make_config("cross_add", {"rgb", "adi"}, 4, 2, true));
  model.eval();
  nn::Tensor x = random_tensor({2, 4, 13, 17}, 8);
  Recorder recorder;
  nn::Tensor observed = model.forward(x, recorder);
  CHECK(max_abs_diff(observed, model.forward(x)) == 0.0);
  REQUIRE(recorder.layers.size() > 4);
  CHECK(recorder.layers[0] == "input Input [2, 4, 13, 17]");
  CHECK(recorder.layers[1] == "pad Pad2d [2, 4, 16, 20]");
  CHECK(recorder.layers[2] == "streams.rgb.input Slice [2, 3, 16, 20]");
  CHECK(recorder.layers[3] == "streams.rgb.enc.0.conv1 Conv2d [2, 4, 16, 20]");
  CHECK(recorder.layers.back() == "crop Crop2d [2, 1, 13, 17]");
  // The blocks' outputs, which forward_trace keeps.
  const std::vector<std::string> rgb_modules(recorder.modules.begin(),
                                             recorder.modules.begin() + 3);
  CHECK(rgb_modules ==
        std::vector<std::string>{"streams.rgb.enc.0", "streams.rgb.enc.1", "streams.rgb.bottleneck"});
  CHECK(recorder.modules.size() == 2 * (2 + 1 + 2));
}

TEST_CASE("fusion: the summary lists every layer and sums to the model", "[fusion][summary]") {
  FusionModel model(make_config("cross_add", {"rgb", "adi"}, 4, 3, true));
  Summary s = summarize(model, 50, 70);
  CHECK(s.total_params == model.parameter_count());
  CHECK(s.padded_height == 56);
  CHECK(s.padded_width == 72);
  auto find = [&](const std::string& name) -> const SummaryRow& {
    for (const auto& r : s.rows)
      if (r.name == name) return r;
    FAIL("no row " << name);
    return s.rows.front();
  };
  const SummaryRow& conv = find("streams.rgb.enc.0.conv1");
  CHECK(conv.output == nn::Shape{1, 4, 56, 72});
  CHECK(conv.macs == 4LL * 56 * 72 * 3 * 9);
  CHECK(conv.params == 4 * 3 * 9);  // no bias before batch norm
  const SummaryRow& up = find("streams.adi.dec.0.up");
  CHECK(up.output == nn::Shape{1, 16, 14, 18});
  CHECK(up.macs == 32LL * 7 * 9 * 16 * 4);  // in_elems * C_out * k * k
  CHECK(find("streams.adi.dec.0.concat").note == "skip: the sum");
  CHECK(find("streams.adi.dec.0.skip_add").note == "streams.adi.enc.2 + streams.rgb.enc.2");
  CHECK(find("fuse").output == nn::Shape{1, 8, 56, 72});
  CHECK(find("head").output == nn::Shape{1, 1, 56, 72});
  CHECK(find("crop").output == nn::Shape{1, 1, 50, 70});
  CHECK(s.rows.back().name == "crop");
  std::string table = format_summary(s);
  CHECK(table.find("streams.rgb.bottleneck.conv2") != std::string::npos);
  CHECK(table.find("(run at 56x72)") != std::string::npos);
  CHECK(with_thousands(1941249) == "1,941,249");
  CHECK(with_thousands(12) == "12");
}

TEST_CASE("fusion: attention fusion has one encoder per input, gates per level, one decoder",
          "[fusion][model][attention]") {
  FusionModel model(make_config("attention", {"rgb", "adi"}, 8, 4, true));
  auto state = model.state_dict();
  auto shape = [&](const std::string& name) { return shape_of(state, name); };
  CHECK(shape("streams.rgb.enc.0.conv1.weight") == nn::Shape{8, 3, 3, 3});
  CHECK(shape("streams.adi.bottleneck.conv2.weight") == nn::Shape{128, 128, 3, 3});
  // Channel attention C -> C/4 -> C, and a 1x1 spatial logit per stream, at every level.
  CHECK(shape("attention.enc.0.rgb.channel.fc1.weight") == nn::Shape{2, 8, 1, 1});
  CHECK(shape("attention.enc.0.rgb.channel.fc2.weight") == nn::Shape{8, 2, 1, 1});
  CHECK(shape("attention.enc.3.adi.spatial.weight") == nn::Shape{1, 64, 1, 1});
  CHECK(shape("attention.bottleneck.adi.channel.fc1.weight") == nn::Shape{32, 128, 1, 1});
  CHECK(shape("attention.bottleneck.rgb.spatial.bias") == nn::Shape{1});
  // One shared decoder reads the fused maps; the streams have none.
  CHECK(shape("dec.0.up.weight") == nn::Shape{128, 64, 2, 2});
  CHECK(shape("dec.3.conv2.weight") == nn::Shape{8, 8, 3, 3});
  CHECK(shape("head.weight") == nn::Shape{1, 8, 1, 1});
  for (const auto& [name, t] : state) {
    INFO(name);
    CHECK(name.find("streams.rgb.dec") == std::string::npos);
  }
  CHECK(model.named_parameters().back().first == "head.bias");

  // Options: no channel attention, reduction; neither gate is an error naming the key.
  ModelOptions spatial_only = make_config("attention", {"rgb", "adi"}, 8);
  spatial_only.attention.channel = false;
  FusionModel s(spatial_only);
  CHECK(s.state_dict().count("attention.enc.0.rgb.channel.fc1.weight") == 0);
  CHECK(s.state_dict().count("attention.enc.0.rgb.spatial.weight") == 1);
  ModelOptions neither = spatial_only;
  neither.attention.spatial = false;
  CHECK_THROWS_WITH(FusionModel(neither), Catch::StartsWith("model.attention:"));
  CHECK_THROWS_WITH(FusionModel(make_config("attention", {"rgb"})), Catch::Contains("at least two"));
}

TEST_CASE("fusion: the spatial gate weights are a softmax across the streams and steer the sum",
          "[fusion][model][attention]") {
  nn::NoGradGuard no_grad;
  ModelOptions c = make_config("attention", {"rgb", "adi", "alt"}, 4, 2);
  FusionModel model(c);
  nn::Tensor x = random_tensor({2, 5, 16, 24}, 3);
  FusionModel::Trace trace = model.forward_trace(x);
  REQUIRE(trace.activations.count("attention.enc.0.weights") == 1);
  const nn::Tensor& w = trace.activations.at("attention.enc.0.weights");
  REQUIRE(w.shape() == nn::Shape{2, 3, 16, 24});
  const int64_t hw = 16 * 24;
  for (int64_t n = 0; n < 2; ++n)
    for (int64_t p = 0; p < hw; ++p) {
      double total = 0;
      for (int64_t s = 0; s < 3; ++s) {
        const float v = w.data()[(n * 3 + s) * hw + p];
        CHECK(v > 0.0f);
        total += v;
      }
      CHECK(total == Approx(1.0).epsilon(1e-5));
    }
  CHECK(trace.activations.at("attention.enc.1.weights").shape() == nn::Shape{2, 3, 8, 12});
  CHECK(trace.activations.at("attention.bottleneck.weights").shape() == nn::Shape{2, 3, 4, 6});
  CHECK(trace.activations.count("dec.1") == 1);

  // A gate that puts all weight on one stream makes the fused map that stream's (attended) map:
  // a large bias on rgb's spatial logit at level 0.
  auto* gates = const_cast<AttentionGates*>(model.attention());
  REQUIRE(gates != nullptr);
  auto state = model.state_dict();
  state.at("attention.enc.0.rgb.spatial.bias").data()[0] = 80.0f;
  FusionModel::Trace steered = model.forward_trace(x);
  const nn::Tensor& ws = steered.activations.at("attention.enc.0.weights");
  for (int64_t n = 0; n < 2; ++n)
    for (int64_t p = 0; p < hw; ++p) CHECK(ws.data()[(n * 3 + 0) * hw + p] == Approx(1.0f));
  // Changing only the adi input then leaves the fused level-0 map unchanged.
  nn::Tensor other = perturb_channels(x, 3, 4);
  FusionModel::Trace moved = model.forward_trace(other);
  CHECK(max_abs_diff(moved.activations.at("attention.enc.0"), steered.activations.at("attention.enc.0")) <
        1e-6);
  CHECK(max_abs_diff(moved.logits, steered.logits) > 1e-6);  // deeper levels still see adi
}

TEST_CASE("fusion: the summary lists the attention gates and sums to the model",
          "[fusion][summary][attention]") {
  FusionModel model(make_config("attention", {"rgb", "adi"}, 4, 2, true));
  Summary s = summarize(model, 20, 28);
  CHECK(s.total_params == model.parameter_count());
  bool fc1 = false, weights = false, decoder = false;
  for (const auto& r : s.rows) {
    if (r.name == "attention.enc.1.adi.channel.fc1") {
      fc1 = true;
      CHECK(r.params == 8 * 2 + 2);
    }
    if (r.name == "attention.bottleneck.weights") {
      weights = true;
      CHECK(r.type == "Softmax");
      CHECK(r.output == nn::Shape{1, 2, 5, 7});
    }
    if (r.name == "dec.0.concat") {
      decoder = true;
      CHECK(r.note == "skip: attention.enc.1");
    }
  }
  CHECK(fc1);
  CHECK(weights);
  CHECK(decoder);
}

TEST_CASE("fusion: gradcheck of one attention fusion point (both gates, two and three streams)",
          "[fusion][attention][gradcheck]") {
  for (int streams : {2, 3}) {
    INFO(streams << " streams");
    nn::Rng rng(21);
    AttentionOptions options;
    options.reduction = 2;
    std::vector<std::string> names = {"rgb", "adi", "alt"};
    names.resize(static_cast<std::size_t>(streams));
    AttentionFusion fusion(names, 4, options, rng);
    std::vector<nn::Tensor> maps;
    for (int s = 0; s < streams; ++s)
      maps.push_back(random_tensor({2, 4, 3, 5}, rng, 0.0f, 2.0f));  // post-ReLU maps
    auto op = [&](const std::vector<nn::Tensor>& in) { return fusion.forward(in).map; };
    const auto result = nn::testing::gradcheck(op, maps);
    INFO(result.message);
    CHECK(result.ok);
  }
}
