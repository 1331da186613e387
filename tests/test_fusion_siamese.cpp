// Siamese streams (model.share_weights): one set of stream convs run by every stream, with
// per-stream stems when the inputs differ in channels and per-stream batch norm. The shared
// weights' gradients are the
// sum of their uses: checked against finite differences of the whole toy model, and against the
// gradients of the untied model holding the same weights in every stream.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdlib>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "fusion/model.h"
#include "fusion/summary.h"
#include "nn/autograd.h"
#include "nn/ops.h"
#include "nn/rng.h"
#include "nn/threads.h"
#include "tests/gradcheck.h"
#include "tests/test_helpers.h"

using namespace roadfuse;
using namespace roadfuse::fusion;

namespace {

[[maybe_unused]] const bool kSingleThreaded = [] {
  if (!std::getenv("ROADFUSE_THREADS")) nn::set_num_threads(1);
  return true;
}();

ModelOptions options(const std::string& topology, const std::vector<std::string>& inputs,
                     bool share, int base = 2, int depth = 2, bool batch_norm = false) {
  ModelOptions o;
  o.topology = topology;
  o.inputs = inputs;
  o.share_weights = share;
  o.base = base;
  o.depth = depth;
  o.batch_norm = batch_norm;
  o.seed = 5;
  return o;
}

using roadfuse::test::max_abs_diff;

nn::Tensor random_input(const nn::Shape& shape, uint64_t seed, float scale = 1.0f) {
  return roadfuse::test::random_tensor(shape, seed, -scale, scale);
}

std::string error_of(const ModelOptions& o) {
  try {
    check_model_options(o);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

// "streams.rgb.enc.0.conv1.weight" -> ("streams.rgb.enc.0.conv1", "weight").
std::pair<std::string, std::string> split_leaf(const std::string& name) {
  const std::size_t dot = name.rfind('.');
  return {name.substr(0, dot), name.substr(dot + 1)};
}

// The tensor of `shared` that the untied model's tensor `name` corresponds to.
std::string shared_name(const FusionModel& shared, const std::string& name) {
  const auto [layer, leaf] = split_leaf(name);
  return shared.weights_of(layer) + "." + leaf;
}

// An untied model holding `shared`'s weights in every stream.
void tie_by_copy(const FusionModel& shared, FusionModel& untied) {
  const auto from = shared.state_dict();
  std::map<std::string, nn::Tensor> state;
  for (const auto& [name, t] : untied.state_dict()) state.emplace(name, from.at(shared_name(shared, name)));
  untied.load_state_dict(state);
}

}  // namespace

TEST_CASE("siamese: share_weights is refused for one-stream topologies, naming the key",
          "[fusion][siamese]") {
  for (const std::string topology : {"single", "early"}) {
    INFO(topology);
    const std::vector<std::string> inputs =
        topology == "single" ? std::vector<std::string>{"rgb"} : std::vector<std::string>{"rgb", "adi"};
    const std::string e = error_of(options(topology, inputs, true));
    CHECK_THAT(e, Catch::StartsWith("model.share_weights:") &&
                      Catch::Contains("\"" + topology + "\" has one stream"));
    CHECK_THROWS_WITH(FusionModel(options(topology, inputs, true)), Catch::StartsWith("model.share_weights:"));
    CHECK(error_of(options(topology, inputs, false)).empty());
  }
  for (const std::string topology : {"late", "cross", "cross_add", "attention"})
    CHECK(error_of(options(topology, {"rgb", "adi"}, true)).empty());
}

TEST_CASE("siamese: the shared tensors are held once, the stems per stream", "[fusion][siamese]") {
  SECTION("inputs of different channels: a stem per stream, no shared first conv") {
    FusionModel m(options("cross_add", {"rgb", "adi"}, true, 4, 2, true));
    CHECK(m.plan().shared);
    CHECK(m.plan().stems);
    const auto state = m.state_dict();
    CHECK(state.at("streams.rgb.stem.weight").shape() == nn::Shape{4, 3, 3, 3});
    CHECK(state.at("streams.adi.stem.weight").shape() == nn::Shape{4, 1, 3, 3});
    CHECK(state.count("streams.rgb.stem.bias") == 0);  // batch norm follows
    CHECK(state.at("shared.enc.0.conv2.weight").shape() == nn::Shape{4, 4, 3, 3});
    CHECK(state.at("shared.dec.1.conv2.weight").shape() == nn::Shape{4, 4, 3, 3});
    CHECK(state.at("shared.dec.0.up.weight").shape() == nn::Shape{16, 8, 2, 2});
    CHECK(state.count("shared.enc.0.conv1.weight") == 0);
    CHECK(state.count("head.weight") == 1);
    // The batch norm per stream, under the names an unshared stream's layers have.
    for (const std::string stream : {"rgb", "adi"}) {
      INFO(stream);
      CHECK(state.at("streams." + stream + ".enc.0.bn1.running_mean").shape() == nn::Shape{4});
      CHECK(state.at("streams." + stream + ".bottleneck.bn2.running_var").shape() == nn::Shape{16});
      CHECK(state.at("streams." + stream + ".dec.1.bn2.weight").shape() == nn::Shape{4});
      CHECK(state.count("streams." + stream + ".dec.0.bn1.num_batches_tracked") == 1);
      CHECK(m.weights_of("streams." + stream + ".dec.0.bn1") == "streams." + stream + ".dec.0.bn1");
    }
    FusionModel untied(options("cross_add", {"rgb", "adi"}, false, 4, 2, true));
    int64_t norm_entries = 0;
    for (const auto& [name, t] : state) {
      INFO(name);
      const bool own = name.rfind("streams.", 0) == 0;
      const bool stem = own && name.find(".stem.") != std::string::npos;
      const bool norm = own && (name.find(".bn1.") != std::string::npos || name.find(".bn2.") != std::string::npos);
      CHECK((stem || norm || name.rfind("shared.", 0) == 0 || name.rfind("head.", 0) == 0));
      CHECK_FALSE((name.rfind("shared.", 0) == 0 && name.find(".bn") != std::string::npos));
      if (norm) {
        ++norm_entries;
        REQUIRE(untied.state_dict().count(name) == 1);  // the unshared model's name
        CHECK(untied.state_dict().at(name).shape() == t.shape());
      }
    }
    // Every batch norm of both streams of the unshared model, each with its 5 tensors.
    int64_t untied_norm_entries = 0;
    for (const auto& [name, t] : untied.state_dict())
      untied_norm_entries += name.find(".bn") != std::string::npos;
    CHECK(norm_entries == untied_norm_entries);
    CHECK(norm_entries == 2 * 5 * 2 * 5);  // streams x (2 enc, bottleneck, 2 dec) x bn1/bn2 x 5
    CHECK(m.streams()[0] == m.streams()[1]);
    CHECK(m.weights_of("streams.adi.enc.0.conv1") == "streams.adi.stem");
    CHECK(m.weights_of("streams.adi.enc.1.conv1") == "shared.enc.1.conv1");
    CHECK(m.weights_of("head") == "head");
    // Everything but the stems, the batch norm and the head is half of the untied model's.
    const int64_t stems = 4 * 4 * 9, head = 8 + 1;
    int64_t norms = 0;
    for (const auto& [name, p] : m.named_parameters())
      if (name.find(".bn") != std::string::npos) norms += p.numel();
    CHECK(norms == 2 * 2 * 2 * (4 + 8 + 16 + 8 + 4));  // streams x weight/bias x bn1/bn2 x widths
    CHECK(untied.parameter_count() - stems - head - norms ==
          2 * (m.parameter_count() - stems - head - norms));
  }
  SECTION("inputs of the same channels: everything shared, no stems") {
    FusionModel m(options("late", {"adi", "alt"}, true));
    CHECK_FALSE(m.plan().stems);
    const auto state = m.state_dict();
    CHECK(state.at("shared.enc.0.conv1.weight").shape() == nn::Shape{2, 1, 3, 3});
    for (const auto& [name, t] : state) {
      INFO(name);
      CHECK(name.rfind("streams.", 0) != 0);
    }
    CHECK(m.weights_of("streams.alt.enc.0.conv1") == "shared.enc.0.conv1");
  }
  SECTION("attention: the encoders shared, the gates and the decoder as without sharing") {
    FusionModel m(options("attention", {"rgb", "adi"}, true, 8));
    const auto state = m.state_dict();
    CHECK(state.count("shared.bottleneck.conv2.weight") == 1);
    CHECK(state.count("shared.dec.0.up.weight") == 0);
    CHECK(state.count("dec.0.up.weight") == 1);
    CHECK(state.count("attention.enc.0.rgb.spatial.weight") == 1);
    CHECK(state.count("attention.enc.0.adi.spatial.weight") == 1);
  }
  SECTION("unshared models keep their names and weights") {
    ModelOptions o = options("cross_add", {"rgb", "adi"}, false);
    FusionModel a(o);
    CHECK(a.state_dict().count("streams.rgb.enc.0.conv1.weight") == 1);
    CHECK(a.weights_of("streams.rgb.enc.0.conv1") == "streams.rgb.enc.0.conv1");
    CHECK(a.stem(0) == nullptr);
  }
}

namespace {

// A two-stream toy Siamese model, as a function of its weights, for tests/gradcheck.h: per-stream
// stems (rgb 3 -> 2 channels, adi 1 -> 2), then the same weights in both streams: a 3x3 conv with
// the fused ReLU (the path of every conv without batch norm), a 3x3 conv + tanh, and a 2x2
// stride-2 transposed conv; the streams are fused by an add (cross_add's skip merge) and a 1x1
// head. A central difference on a shared weight moves both streams, so it measures the sum of
// the weight's uses, which the tape must have accumulated.
nn::Tensor toy_siamese(const std::vector<nn::Tensor>& in) {
  // in: x_rgb, x_adi, stem_rgb, stem_adi, shared conv_relu w, b, shared conv w, b, up w, b, head w
  const nn::Conv2dOptions same{1, 1, 1};
  nn::ConvTranspose2dOptions up;
  up.stride = 2;
  std::vector<nn::Tensor> streams;
  for (int s = 0; s < 2; ++s) {
    nn::Tensor h = nn::conv2d(in[static_cast<std::size_t>(s)], in[2 + static_cast<std::size_t>(s)], {}, same);
    h = nn::conv2d_relu(h, in[4], in[5], same);
    h = nn::tanh(nn::conv2d(h, in[6], in[7], same));
    streams.push_back(nn::conv_transpose2d(h, in[8], in[9], up));
  }
  return nn::conv2d(nn::add(streams[0], streams[1]), in[10], {}, {});
}

// The stem outputs' pre-activations of the shared conv_relu, both streams, for the kink check.
std::vector<float> toy_preactivations(const std::vector<nn::Tensor>& in) {
  nn::NoGradGuard no_grad;
  const nn::Conv2dOptions same{1, 1, 1};
  std::vector<float> out;
  for (int s = 0; s < 2; ++s) {
    const nn::Tensor h = nn::conv2d(in[static_cast<std::size_t>(s)], in[2 + static_cast<std::size_t>(s)], {}, same);
    for (float v : nn::conv2d(h, in[4], in[5], same).to_vector()) out.push_back(v);
  }
  return out;
}

}  // namespace

TEST_CASE("siamese: gradcheck of a two-stream toy model with shared weights", "[fusion][siamese][gradcheck]") {
  nn::testing::GradcheckOptions options;
  options.eps = 1e-3;
  nn::Rng rng(41);
  std::vector<nn::Tensor> in;
  // Redrawn (seeded, so always the same) until no pre-activation of the ReLU is within what a
  // central difference can move it: the kink would show up as a wrong element.
  for (int attempt = 0;; ++attempt) {
    REQUIRE(attempt < 500);
    in = {nn::testing::random_tensor({2, 3, 3, 4}, rng), nn::testing::random_tensor({2, 1, 3, 4}, rng),
          nn::testing::random_tensor({2, 3, 3, 3}, rng, -0.5f, 0.5f),
          nn::testing::random_tensor({2, 1, 3, 3}, rng, -0.5f, 0.5f),
          nn::testing::random_tensor({2, 2, 3, 3}, rng, -0.5f, 0.5f), nn::testing::random_tensor({2}, rng),
          nn::testing::random_tensor({2, 2, 3, 3}, rng, -0.5f, 0.5f), nn::testing::random_tensor({2}, rng),
          nn::testing::random_tensor({2, 2, 2, 2}, rng), nn::testing::random_tensor({2}, rng),
          nn::testing::random_tensor({1, 2, 1, 1}, rng)};
    float closest = 1e9f;
    for (float v : toy_preactivations(in)) closest = std::min(closest, std::abs(v));
    // A pre-activation moves by at most (sum |input| over the receptive field) * eps <= 40 eps.
    if (closest > 40 * options.eps) break;
  }
  const auto result = nn::testing::gradcheck(toy_siamese, in, options);
  INFO(result.message);
  CHECK(result.ok);

  // The shared weights' gradients are the sums of the streams' own: with each stream given its
  // own copy of the weights (an untied model), the copies' gradients add up to the shared ones.
  auto untied = [](const std::vector<nn::Tensor>& w) {
    const nn::Conv2dOptions same{1, 1, 1};
    nn::ConvTranspose2dOptions up;
    up.stride = 2;
    std::vector<nn::Tensor> streams;
    for (std::size_t s = 0; s < 2; ++s) {
      const std::size_t o = 11 + 6 * s;  // this stream's copies of in[4..9]
      nn::Tensor h = nn::conv2d(w[s], w[2 + s], {}, same);
      h = nn::conv2d_relu(h, w[o], w[o + 1], same);
      h = nn::tanh(nn::conv2d(h, w[o + 2], w[o + 3], same));
      streams.push_back(nn::conv_transpose2d(h, w[o + 4], w[o + 5], up));
    }
    return nn::conv2d(nn::add(streams[0], streams[1]), w[10], {}, {});
  };
  std::vector<nn::Tensor> shared, copies;
  for (const auto& t : in) shared.push_back(t.clone());
  for (const auto& t : in) copies.push_back(t.clone());
  for (int s = 0; s < 2; ++s)
    for (std::size_t i = 4; i <= 9; ++i) copies.push_back(in[i].clone());
  for (auto* set : {&shared, &copies})
    for (auto& t : *set) t.set_requires_grad(true);
  nn::Rng grad_rng(42);
  const nn::Tensor y = toy_siamese(shared);
  const nn::Tensor g = nn::testing::random_tensor(y.shape(), grad_rng);
  nn::testing::dot_with_constant(y, g).backward();
  nn::testing::dot_with_constant(untied(copies), g).backward();
  for (std::size_t i = 4; i <= 9; ++i) {
    INFO("shared input " << i);
    const nn::Tensor a = copies[11 + (i - 4)].grad_tensor(), b = copies[17 + (i - 4)].grad_tensor();
    nn::Tensor sum = nn::add(a, b);
    const nn::Tensor ours = shared[i].grad_tensor();
    double scale = 0.0;
    for (float v : ours.to_vector()) scale = std::max(scale, double{std::abs(v)});
    CHECK(scale > 0.0);
    CHECK(max_abs_diff(ours, sum) <= 1e-6 * scale);
    // The two uses differ (a copy alone is not the sum), except for the upsampler's bias, whose
    // gradient is the same sum of the fused map's gradient in both streams.
    if (i != 9) CHECK(max_abs_diff(a, b) > 0.0);
  }
}

// The real model: the directional derivative along random changes of the shared weights only,
// by central differences, against the tape's gradients. A sum over every shared weight, so a
// missing stream's contribution (half of it) would be far outside the tolerance, while the ReLU
// and max-pool kinks a perturbation crosses move it by little.
TEST_CASE("siamese: central differences of the model along its shared weights", "[fusion][siamese][gradcheck]") {
  for (const bool batch_norm : {false, true}) {
    INFO((batch_norm ? "with" : "without") << " batch norm");
    FusionModel model(options("cross_add", {"rgb", "adi"}, true, 4, 2, batch_norm));
    model.train();
    const nn::Tensor x = random_input({2, 4, 12, 16}, 43, batch_norm ? 1.0f : 50.0f);
    nn::Rng rng(44);
    const nn::Tensor y0 = model.forward(x);
    const nn::Tensor g = nn::testing::random_tensor(y0.shape(), rng);
    nn::autograd::clear_tape();
    model.zero_grad();
    nn::testing::dot_with_constant(model.forward(x), g).backward();
    double analytic = 0.0;
    std::vector<std::pair<nn::Tensor, nn::Tensor>> moved;  // (parameter, direction)
    for (const auto& [name, p] : model.named_parameters()) {
      if (name.rfind("shared.", 0) != 0) continue;
      nn::Tensor v = nn::testing::random_tensor(p.shape(), rng);
      for (int64_t i = 0; i < p.numel(); ++i) analytic += double{p.grad()[i]} * v.data()[i];
      moved.emplace_back(p, v);
    }
    REQUIRE(moved.size() > 10);
    nn::NoGradGuard no_grad;
    // Measured: the difference converges to the tape's value as eps shrinks. Without batch norm
    // it is within 0.4 % from 1e-4 down to 1e-5; with the per-stream batch norm of these small
    // maps the kinks a step crosses weigh more (16 % off at 1e-4), and from 3e-5 down to 1e-5 it
    // is within 0.5 %. A stream's uses left out would be ~50 %.
    const double eps = batch_norm ? 3e-5 : 1e-4;
    auto f_at = [&](double t) {
      for (auto& [p, v] : moved)
        for (int64_t i = 0; i < p.numel(); ++i) p.data()[i] += static_cast<float>(t * v.data()[i]);
      const double f = nn::testing::dot_in_double(model.forward(x), g);
      for (auto& [p, v] : moved)
        for (int64_t i = 0; i < p.numel(); ++i) p.data()[i] -= static_cast<float>(t * v.data()[i]);
      return f;
    };
    const double numeric = (f_at(eps) - f_at(-eps)) / (2 * eps);
    INFO("analytic " << analytic << ", numeric " << numeric);
    CHECK(std::abs(analytic) > 1e-3);
    CHECK(std::abs(analytic - numeric) <= 2e-2 * std::abs(numeric));
  }
}

TEST_CASE("siamese: a shared weight's gradient is the sum of the untied streams' gradients",
          "[fusion][siamese]") {
  struct Case {
    std::string topology;
    std::vector<std::string> inputs;
    bool batch_norm;
  };
  for (const Case& c : {Case{"cross_add", {"rgb", "adi"}, false}, Case{"cross", {"rgb", "adi"}, true},
                        Case{"late", {"adi", "alt"}, false}, Case{"attention", {"rgb", "adi"}, true}}) {
    INFO(c.topology << " " << c.inputs[0] << "+" << c.inputs[1] << (c.batch_norm ? " with batch norm" : ""));
    // The channel gates have base / 4 hidden units: base 16 keeps some alive at level 0.
    const int base = c.topology == "attention" ? 16 : 4;
    FusionModel shared(options(c.topology, c.inputs, true, base, 2, c.batch_norm));
    FusionModel untied(options(c.topology, c.inputs, false, base, 2, c.batch_norm));
    tie_by_copy(shared, untied);
    shared.train();
    untied.train();
    const nn::Tensor x = random_input({2, shared.input_channels(), 12, 20}, 32, 50.0f);
    nn::Tensor target = nn::Tensor::zeros({2, 1, 12, 20});
    for (int64_t i = 0; i < target.numel(); i += 3) target.data()[i] = 1.0f;

    // One forward and backward at a time: backward runs (and clears) the thread's whole tape.
    const nn::Tensor a = shared.forward(x);
    nn::binary_cross_entropy_with_logits(a, target).backward();
    const nn::Tensor b = untied.forward(x);
    nn::binary_cross_entropy_with_logits(b, target).backward();
    CHECK(max_abs_diff(a, b) == 0.0);  // the same arithmetic in the same order

    std::map<std::string, nn::Tensor> sums;
    std::map<std::string, int> uses;
    for (const auto& [name, p] : untied.named_parameters()) {
      INFO(name);
      REQUIRE(p.has_grad());
      const std::string to = shared_name(shared, name);
      auto it = sums.find(to);
      if (it == sums.end()) it = sums.emplace(to, nn::Tensor::zeros(p.shape())).first;
      for (int64_t i = 0; i < p.numel(); ++i) it->second.data()[i] += p.grad()[i];
      ++uses[to];
    }
    const auto named = shared.named_parameters();
    REQUIRE(sums.size() == named.size());
    for (const auto& [name, p] : named) {
      INFO(name);
      REQUIRE(p.has_grad());
      CHECK(uses.at(name) == (name.rfind("shared.", 0) == 0 ? 2 : 1));
      double scale = 0.0;
      for (int64_t i = 0; i < p.numel(); ++i) scale = std::max(scale, std::abs(double{p.grad()[i]}));
      // (A gate of a narrow attention model can start dead; the shared weights must not be.)
      if (name.rfind("shared.", 0) == 0) CHECK(scale > 0.0);
      CHECK(max_abs_diff(p.grad_tensor(), sums.at(name)) <= 1e-5 * scale);
    }
  }
}

TEST_CASE("siamese: the summary counts the shared parameters once and says whose they are",
          "[fusion][siamese][summary]") {
  FusionModel m(options("cross_add", {"rgb", "adi"}, true, 4, 3, true));
  const Summary s = summarize(m, 40, 56);
  CHECK(s.total_params == m.parameter_count());
  CHECK(s.shared_weights);
  CHECK(s.stem_params == 4 * 3 * 9 + 4 * 9);  // no biases before batch norm
  // Per stream, bn1 and bn2 (weight and bias) of 3 encoder blocks, the bottleneck, 3 decoder blocks.
  CHECK(s.stream_norm_params == 2 * 2 * 2 * (4 + 8 + 16 + 32 + 16 + 8 + 4));
  const int64_t head = 8 + 1;
  CHECK(s.shared_params == m.parameter_count() - s.stem_params - s.stream_norm_params - head);
  auto find = [&](const std::string& name) -> const SummaryRow& {
    for (const auto& r : s.rows)
      if (r.name == name) return r;
    FAIL("no row " << name);
    return s.rows.front();
  };
  const SummaryRow& first = find("streams.rgb.enc.1.conv1");
  const SummaryRow& second = find("streams.adi.enc.1.conv1");
  CHECK(first.params == 8 * 4 * 9);
  CHECK(first.note == "weights shared.enc.1.conv1, shared by the 2 streams");
  CHECK(second.params == 0);
  CHECK(second.macs == first.macs);  // each stream still runs the layer
  CHECK(second.note == "weights shared.enc.1.conv1, counted at streams.rgb.enc.1.conv1");
  CHECK(find("streams.adi.enc.0.conv1").params == 4 * 9);
  CHECK(find("streams.adi.enc.0.conv1").note == "weights streams.adi.stem (this stream's stem)");
  CHECK(find("streams.adi.dec.0.up").params == 0);
  CHECK(find("streams.rgb.enc.1.bn1").params == 2 * 8);
  CHECK(find("streams.adi.enc.1.bn1").params == 2 * 8);  // its own, counted per stream
  CHECK(find("streams.adi.enc.1.bn1").note == "this stream's batch norm");
  CHECK(find("head").note.empty());
  const std::string table = format_summary(s);
  CHECK_THAT(table, Catch::Contains("shared weights: " + with_thousands(s.shared_params) +
                                    " parameters in \"shared\", run by every stream and counted "
                                    "once; 144 in the per-stream stems; 704 in the per-stream batch norm; "
                                    "9 in the rest"));
  // Without sharing nothing of this appears.
  FusionModel untied(options("cross_add", {"rgb", "adi"}, false, 4, 3, true));
  const Summary u = summarize(untied, 40, 56);
  CHECK(u.total_params == untied.parameter_count());
  CHECK(format_summary(u).find("shared") == std::string::npos);
}

TEST_CASE("siamese: dropout and batch norm run per stream through the shared modules",
          "[fusion][siamese]") {
  // Each stream's batch norm sees only that stream's maps, in training (batch statistics) and in
  // the running statistics evaluation uses: after the same training forwards the Siamese model
  // matches, in eval mode, the unshared model holding its convs in both streams, whose running
  // statistics are per stream by construction. The inputs differ in scale and offset (as RGB
  // and LiDAR maps do), so one set of statistics for both streams could not match.
  FusionModel shared(options("cross_add", {"rgb", "adi"}, true, 4, 2, true));
  FusionModel untied(options("cross_add", {"rgb", "adi"}, false, 4, 2, true));
  tie_by_copy(shared, untied);
  nn::Tensor x = random_input({2, 4, 8, 12}, 33);
  for (int64_t n = 0; n < 2; ++n)
    for (int64_t i = 0; i < 8 * 12; ++i) {
      float& adi = x.data()[(n * 4 + 3) * 8 * 12 + i];
      adi = 20.0f * adi + 5.0f;
    }
  {
    nn::NoGradGuard no_grad;
    shared.train();
    untied.train();
    for (int step = 0; step < 3; ++step) {
      shared.forward(x);
      untied.forward(x);
    }
  }
  const auto state = shared.state_dict(), untied_state = untied.state_dict();
  for (const std::string stream : {"rgb", "adi"})
    for (const std::string layer : {"enc.0.bn1", "bottleneck.bn2", "dec.1.bn2"}) {
      const std::string name = "streams." + stream + "." + layer;
      INFO(name);
      CHECK(state.at(name + ".num_batches_tracked").item() == 3.0f);  // once per forward
      CHECK(max_abs_diff(state.at(name + ".running_mean"), untied_state.at(name + ".running_mean")) == 0.0);
      CHECK(max_abs_diff(state.at(name + ".running_var"), untied_state.at(name + ".running_var")) == 0.0);
    }
  CHECK(max_abs_diff(state.at("streams.rgb.enc.0.bn1.running_mean"),
                     state.at("streams.adi.enc.0.bn1.running_mean")) > 0.1);
  shared.eval();
  untied.eval();
  nn::NoGradGuard no_grad;
  CHECK(max_abs_diff(shared.forward(x), untied.forward(x)) == 0.0);
}
