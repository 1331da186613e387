// Gradient checks of every differentiable op, as one table of cases run by tests/gradcheck.h.
// Non-smooth ops get inputs away from their kinks: no ties in pooling windows, no values near 0
// under relu. Convolutions are checked through the ops (the dispatched kernels) and through the
// reference kernels directly, since those are the oracle for every fast kernel.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <string>
#include <vector>

#include "nn/autograd.h"
#include "nn/conv_algorithm.h"
#include "nn/conv_kernels.h"
#include "nn/ops.h"
#include "nn/rng.h"
#include "tests/gradcheck.h"

using namespace roadfuse::nn;
using roadfuse::nn::testing::gradcheck;
using roadfuse::nn::testing::GradcheckOptions;
using roadfuse::nn::testing::OpFunction;
using roadfuse::nn::testing::random_away_from_zero;
using roadfuse::nn::testing::random_distinct;
using roadfuse::nn::testing::random_tensor;

namespace {

struct Case {
  std::string name;
  OpFunction op;
  std::vector<Tensor> inputs;
  GradcheckOptions options = {};
};

void run_cases(const std::vector<Case>& cases) {
  for (const Case& c : cases) {
    const auto result = gradcheck(c.op, c.inputs, c.options);
    INFO(c.name << ": " << result.message);
    CHECK(result.ok);
  }
}

// The reference kernels wrapped as a differentiable op, bypassing the dispatchers.
Tensor conv2d_via_reference(const Tensor& x, const Tensor& w, const Tensor& b,
                            const Conv2dOptions& o) {
  ConvGeometry g;
  g.N = static_cast<int>(x.size(0));
  g.C = static_cast<int>(x.size(1));
  g.H = static_cast<int>(x.size(2));
  g.W = static_cast<int>(x.size(3));
  g.O = static_cast<int>(w.size(0));
  g.K = static_cast<int>(w.size(2));
  g.stride = o.stride;
  g.padding = o.padding;
  g.dilation = o.dilation;
  g.OH = static_cast<int>(conv_output_size(g.H, g.K, o));
  g.OW = static_cast<int>(conv_output_size(g.W, g.K, o));
  Tensor y = Tensor::empty({g.N, g.O, g.OH, g.OW});
  conv2d_forward_reference(x.data(), w.data(), b.defined() ? b.data() : nullptr, y.data(), g);
  if (autograd::should_record({&x, &w, &b})) {
    autograd::record(y, [x = x, w = w, b = b, y, g]() mutable {
      conv2d_backward_reference(x.data(), w.data(), y.grad(), x.grad(), w.grad(),
                                b.defined() ? b.grad() : nullptr, g);
    });
  }
  return y;
}

Tensor conv_transpose2d_via_reference(const Tensor& x, const Tensor& w, const Tensor& b,
                                      const ConvTranspose2dOptions& o) {
  ConvGeometry g;
  g.N = static_cast<int>(x.size(0));
  g.C = static_cast<int>(x.size(1));
  g.H = static_cast<int>(x.size(2));
  g.W = static_cast<int>(x.size(3));
  g.O = static_cast<int>(w.size(1));
  g.K = static_cast<int>(w.size(2));
  g.stride = o.stride;
  g.padding = o.padding;
  g.dilation = o.dilation;
  g.output_padding = o.output_padding;
  g.OH = static_cast<int>(conv_transpose_output_size(g.H, g.K, o));
  g.OW = static_cast<int>(conv_transpose_output_size(g.W, g.K, o));
  Tensor y = Tensor::empty({g.N, g.O, g.OH, g.OW});
  conv_transpose2d_forward_reference(x.data(), w.data(), b.defined() ? b.data() : nullptr, y.data(),
                                     g);
  if (autograd::should_record({&x, &w, &b})) {
    autograd::record(y, [x = x, w = w, b = b, y, g]() mutable {
      conv_transpose2d_backward_reference(x.data(), w.data(), y.grad(), x.grad(), w.grad(),
                                          b.defined() ? b.grad() : nullptr, g);
    });
  }
  return y;
}

struct ConvCase {
  std::string name;
  int N, C, H, W, O, K;
  Conv2dOptions options;
  bool bias;
};

struct ConvTransposeCase {
  std::string name;
  int N, C, H, W, O, K;
  ConvTranspose2dOptions options;
  bool bias;
};

}  // namespace

TEST_CASE("nn: gradcheck rejects wrong backwards", "[nn][gradcheck]") {
  // The checker itself must bite: y = 3x with a backward that is wrong in each of three ways: a
  // flipped sign, assigning instead of adding, and skipping an element.
  Rng rng(7);
  const Tensor input = random_tensor({2, 3}, rng);
  auto op_with_backward = [](auto backward) {
    return [backward](const std::vector<Tensor>& in) {
      Tensor y = Tensor::empty(in[0].shape());
      y.vec() = 3.0f * in[0].vec();
      if (autograd::should_record({&in[0]}))
        autograd::record(y, [x = in[0], y, backward]() mutable { backward(x, y); });
      return y;
    };
  };
  const OpFunction right = op_with_backward([](Tensor& x, Tensor& y) {
    VecMap(x.grad(), x.numel()) += 3.0f * ConstVecMap(y.grad(), y.numel());
  });
  const OpFunction flipped_sign = op_with_backward([](Tensor& x, Tensor& y) {
    VecMap(x.grad(), x.numel()) -= 3.0f * ConstVecMap(y.grad(), y.numel());
  });
  const OpFunction assigns = op_with_backward([](Tensor& x, Tensor& y) {
    VecMap(x.grad(), x.numel()) = 3.0f * ConstVecMap(y.grad(), y.numel());
  });
  const OpFunction forgets_one = op_with_backward([](Tensor& x, Tensor& y) {
    VecMap(x.grad(), x.numel() - 1) += 3.0f * ConstVecMap(y.grad(), y.numel() - 1);
  });
  CHECK(gradcheck(right, {input}).ok);
  const auto flipped = gradcheck(flipped_sign, {input});
  CHECK_FALSE(flipped.ok);
  CHECK(flipped.worst_relative_error > 1.5);
  CHECK_FALSE(gradcheck(assigns, {input}).ok);
  CHECK_FALSE(gradcheck(forgets_one, {input}).ok);
}

TEST_CASE("nn: gradcheck conv2d", "[nn][gradcheck][conv]") {
  const std::vector<ConvCase> table = {
      {"3x3 odd size", 1, 2, 7, 5, 3, 3, {}, true},
      {"3x3 padding 1, batch 2", 2, 3, 6, 7, 2, 3, {1, 1, 1}, true},
      {"3x3 stride 2 padding 1", 2, 2, 9, 8, 3, 3, {2, 1, 1}, true},
      {"3x3 dilation 2 padding 2", 1, 2, 8, 9, 2, 3, {1, 2, 2}, true},
      {"1x1 without bias", 2, 4, 3, 5, 3, 1, {}, false},
      {"5x5 stride 2 padding 2 non-square", 1, 2, 6, 11, 2, 5, {2, 2, 1}, true},
      {"2x2 even kernel stride 2", 2, 3, 6, 6, 2, 2, {2, 0, 1}, false},
  };
  std::vector<Case> cases;
  Rng rng(11);
  for (const ConvCase& c : table) {
    std::vector<Tensor> inputs;
    inputs.reserve(3);
    inputs.push_back(random_tensor({c.N, c.C, c.H, c.W}, rng));
    inputs.push_back(random_tensor({c.O, c.C, c.K, c.K}, rng));
    if (c.bias) inputs.push_back(random_tensor({c.O}, rng));
    const Conv2dOptions o = c.options;
    cases.push_back({std::string("conv2d ").append(c.name),
                     [o](const std::vector<Tensor>& in) {
                       return conv2d(in[0], in[1], in.size() > 2 ? in[2] : Tensor(), o);
                     },
                     inputs});
    cases.push_back({std::string("conv2d reference kernel ").append(c.name),
                     [o](const std::vector<Tensor>& in) {
                       return conv2d_via_reference(in[0], in[1], in.size() > 2 ? in[2] : Tensor(),
                                                   o);
                     },
                     inputs});
    // The Winograd kernels (train.conv_algorithm winograd) on the 3x3 stride-1 cases.
    if (c.K == 3 && o.stride == 1 && o.dilation == 1 && o.padding <= 2)
      cases.push_back({std::string("conv2d winograd ").append(c.name),
                       [o](const std::vector<Tensor>& in) {
                         const ConvAlgorithmGuard winograd(ConvAlgorithm::winograd);
                         return conv2d(in[0], in[1], in.size() > 2 ? in[2] : Tensor(), o);
                       },
                       inputs});
  }
  run_cases(cases);
}

// conv2d_relu has a kink where a pre-activation is 0. Inputs are redrawn (from a seeded Rng, so
// always the same ones) until every pre-activation is further from 0 than a central difference
// can move it: one input, weight or bias moved by eps moves a pre-activation by at most eps
// (all values lie in [-1, 1)).
TEST_CASE("nn: gradcheck conv2d_relu", "[nn][gradcheck][conv]") {
  const std::vector<ConvCase> table = {
      {"3x3 padding 1", 1, 2, 5, 6, 3, 3, {1, 1, 1}, true},
      {"3x3 padding 1, batch 2, without bias", 2, 3, 4, 5, 2, 3, {1, 1, 1}, false},
      {"3x3 stride 2 padding 1", 1, 2, 7, 6, 3, 3, {2, 1, 1}, true},
      {"1x1", 2, 3, 3, 4, 2, 1, {}, true},
  };
  GradcheckOptions options;
  options.eps = 1e-3;
  std::vector<Case> cases;
  Rng rng(14);
  for (const ConvCase& c : table) {
    const Conv2dOptions o = c.options;
    std::vector<Tensor> inputs;
    for (int attempt = 0;; ++attempt) {
      REQUIRE(attempt < 200);
      inputs.clear();
      inputs.push_back(random_tensor({c.N, c.C, c.H, c.W}, rng));
      inputs.push_back(random_tensor({c.O, c.C, c.K, c.K}, rng));
      if (c.bias) inputs.push_back(random_tensor({c.O}, rng));
      NoGradGuard no_grad;
      const Tensor pre = conv2d(inputs[0], inputs[1], c.bias ? inputs[2] : Tensor(), o);
      const double reach = options.eps;
      float closest = 1e9f;
      for (float v : pre.to_vector()) closest = std::min(closest, std::abs(v));
      if (closest > 2.0 * reach) break;
    }
    cases.push_back({std::string("conv2d_relu ").append(c.name),
                     [o](const std::vector<Tensor>& in) {
                       return conv2d_relu(in[0], in[1], in.size() > 2 ? in[2] : Tensor(), o);
                     },
                     inputs, options});
  }
  run_cases(cases);
}

TEST_CASE("nn: gradcheck conv_transpose2d", "[nn][gradcheck][conv]") {
  const std::vector<ConvTransposeCase> table = {
      {"2x2 stride 2 (the U-Net upsampler)", 2, 3, 4, 5, 2, 2, {2, 0, 0, 1}, true},
      {"3x3 stride 1", 1, 2, 5, 4, 3, 3, {1, 0, 0, 1}, true},
      {"3x3 stride 2 padding 1 output_padding 1", 2, 2, 4, 3, 2, 3, {2, 1, 1, 1}, true},
      {"4x4 stride 2 padding 1 without bias", 1, 3, 3, 4, 2, 4, {2, 1, 0, 1}, false},
      {"3x3 dilation 2", 1, 2, 3, 4, 2, 3, {1, 1, 0, 2}, true},
      {"1x1", 2, 3, 3, 2, 4, 1, {1, 0, 0, 1}, true},
  };
  std::vector<Case> cases;
  Rng rng(12);
  for (const ConvTransposeCase& c : table) {
    std::vector<Tensor> inputs;
    inputs.reserve(3);
    inputs.push_back(random_tensor({c.N, c.C, c.H, c.W}, rng));
    inputs.push_back(random_tensor({c.C, c.O, c.K, c.K}, rng));
    if (c.bias) inputs.push_back(random_tensor({c.O}, rng));
    const ConvTranspose2dOptions o = c.options;
    cases.push_back({std::string("conv_transpose2d ").append(c.name),
                     [o](const std::vector<Tensor>& in) {
                       return conv_transpose2d(in[0], in[1], in.size() > 2 ? in[2] : Tensor(), o);
                     },
                     inputs});
    cases.push_back({std::string("conv_transpose2d reference kernel ").append(c.name),
                     [o](const std::vector<Tensor>& in) {
                       return conv_transpose2d_via_reference(in[0], in[1],
                                                             in.size() > 2 ? in[2] : Tensor(), o);
                     },
                     inputs});
  }
  run_cases(cases);
}

TEST_CASE("nn: gradcheck pooling and elementwise ops", "[nn][gradcheck]") {
  Rng rng(13);
  const Shape shape = {2, 3, 4, 5};
  std::vector<Case> cases = {
      {"max_pool2d 2x2",
       [](const auto& in) { return max_pool2d(in[0], 2); },
       {random_distinct({2, 3, 6, 8}, rng)}},
      {"max_pool2d 3x3 stride 2, odd size floors",
       [](const auto& in) { return max_pool2d(in[0], 3, 2); },
       {random_distinct({1, 2, 7, 9}, rng)}},
      {"max_pool2d 2x2 on 5x7 drops the last row and column",
       [](const auto& in) { return max_pool2d(in[0], 2); },
       {random_distinct({1, 2, 5, 7}, rng)}},
      {"relu", [](const auto& in) { return relu(in[0]); }, {random_away_from_zero(shape, rng)}},
      {"leaky_relu 0.2",
       [](const auto& in) { return leaky_relu(in[0], 0.2f); },
       {random_away_from_zero(shape, rng)}},
      {"sigmoid",
       [](const auto& in) { return sigmoid(in[0]); },
       {random_tensor(shape, rng, -3.0f, 3.0f)}},
      {"tanh",
       [](const auto& in) { return tanh(in[0]); },
       {random_tensor(shape, rng, -2.0f, 2.0f)}},
      {"add",
       [](const auto& in) { return add(in[0], in[1]); },
       {random_tensor(shape, rng), random_tensor(shape, rng)}},
      {"add of a tensor to itself",
       [](const auto& in) { return add(in[0], in[0]); },
       {random_tensor(shape, rng)}},
      {"mul",
       [](const auto& in) { return mul(in[0], in[1]); },
       {random_tensor(shape, rng), random_tensor(shape, rng)}},
      {"mul_broadcast over channels [N,C,1,1] (squeeze-and-excitation)",
       [](const auto& in) { return mul_broadcast(in[0], in[1]); },
       {random_tensor(shape, rng), random_tensor({2, 3, 1, 1}, rng)}},
      {"mul_broadcast over pixels [N,1,H,W] (a spatial gate)",
       [](const auto& in) { return mul_broadcast(in[0], in[1]); },
       {random_tensor(shape, rng), random_tensor({2, 1, 4, 5}, rng)}},
      {"mul_broadcast shared by the batch [1,C,1,W]",
       [](const auto& in) { return mul_broadcast(in[0], in[1]); },
       {random_tensor(shape, rng), random_tensor({1, 3, 1, 5}, rng)}},
      {"mul_broadcast of a tensor by its own pooled map",
       [](const auto& in) { return mul_broadcast(in[0], global_avg_pool2d(in[0])); },
       {random_tensor(shape, rng)}},
      {"softmax_channels", [](const auto& in) { return softmax_channels(in[0]); },
       {random_tensor(shape, rng, -2.0f, 2.0f)}},
      {"softmax_channels of two streams' logit maps",
       [](const auto& in) { return softmax_channels(concat({in[0], in[1]}, 1)); },
       {random_tensor({2, 1, 4, 5}, rng, -3.0f, 3.0f), random_tensor({2, 1, 4, 5}, rng, -3.0f, 3.0f)}},
      {"global_avg_pool2d", [](const auto& in) { return global_avg_pool2d(in[0]); },
       {random_tensor(shape, rng)}},
      {"scale", [](const auto& in) { return scale(in[0], -1.5f); }, {random_tensor(shape, rng)}},
      {"sum", [](const auto& in) { return sum(in[0]); }, {random_tensor(shape, rng)}},
      {"mean", [](const auto& in) { return mean(in[0]); }, {random_tensor(shape, rng)}},
      {"reshape",
       [](const auto& in) {
         return in[0].reshape({6, 20});
       },
       {random_tensor(shape, rng)}},
      {"relu after conv (a chain on the tape)",
       [](const auto& in) {
         return relu(conv2d(in[0], in[1], Tensor(), {1, 1, 1}));
       },
       {random_tensor({1, 2, 5, 5}, rng), random_tensor({2, 2, 3, 3}, rng)}},
  };
  // The chained case can land a pre-activation near 0; relu's kink then shows up as one
  // bad element. Its inputs are fixed (seeded), and checked to avoid the kink below.
  {
    NoGradGuard no_grad;
    const Tensor pre = conv2d(cases.back().inputs[0], cases.back().inputs[1], Tensor(), {1, 1, 1});
    float closest = 1e9f;
    for (float v : pre.to_vector()) closest = std::min(closest, std::abs(v));
    REQUIRE(closest > 2.0f * 0.02f);  // a relu input moves by at most sum|w| * eps
  }
  run_cases(cases);
}

TEST_CASE("nn: gradcheck shape ops", "[nn][gradcheck]") {
  Rng rng(14);
  std::vector<Case> cases = {
      {"concat channels",
       [](const auto& in) { return concat(in, 1); },
       {random_tensor({2, 2, 3, 4}, rng), random_tensor({2, 3, 3, 4}, rng),
        random_tensor({2, 1, 3, 4}, rng)}},
      {"concat batch",
       [](const auto& in) { return concat(in, 0); },
       {random_tensor({1, 2, 3, 4}, rng), random_tensor({2, 2, 3, 4}, rng)}},
      {"concat last dim (-1)",
       [](const auto& in) { return concat(in, -1); },
       {random_tensor({1, 2, 3, 2}, rng), random_tensor({1, 2, 3, 5}, rng)}},
      {"concat a tensor with itself",
       [](const auto& in) {
         return concat({in[0], in[0]}, 1);
       },
       {random_tensor({1, 2, 3, 3}, rng)}},
      {"slice_channels",
       [](const auto& in) { return slice_channels(in[0], 1, 3); },
       {random_tensor({2, 4, 3, 3}, rng)}},
      {"pad2d zeros",
       [](const auto& in) { return pad2d(in[0], 1, 2, 0, 3, PadMode::Zeros); },
       {random_tensor({2, 2, 3, 4}, rng)}},
      {"pad2d constant 0.5",
       [](const auto& in) { return pad2d(in[0], 2, 1, 1, 1, PadMode::Zeros, 0.5f); },
       {random_tensor({1, 2, 3, 4}, rng)}},
      {"pad2d replicate",
       [](const auto& in) { return pad2d(in[0], 2, 1, 3, 2, PadMode::Replicate); },
       {random_tensor({2, 2, 3, 4}, rng)}},
      {"pad2d reflect",
       [](const auto& in) { return pad2d(in[0], 2, 1, 3, 2, PadMode::Reflect); },
       {random_tensor({2, 2, 3, 4}, rng)}},
      {"crop2d",
       [](const auto& in) { return crop2d(in[0], 1, 2, 3, 4); },
       {random_tensor({2, 2, 5, 7}, rng)}},
  };
  run_cases(cases);
}

TEST_CASE("nn: gradcheck batch_norm2d and dropout", "[nn][gradcheck]") {
  Rng rng(15);
  const Shape shape = {3, 2, 3, 4};
  auto bn = [](bool training, bool affine) {
    return [training, affine](const std::vector<Tensor>& in) {
      // Fresh running stats per call: training mode updates them in place.
      Tensor running_mean = Tensor::from_vector({2}, {0.2f, -0.1f});
      Tensor running_var = Tensor::from_vector({2}, {1.5f, 0.7f});
      return batch_norm2d(in[0], affine ? in[1] : Tensor(), affine ? in[2] : Tensor(), running_mean,
                          running_var, training);
    };
  };
  std::vector<Case> cases = {
      {"batch_norm2d training",
       bn(true, true),
       {random_tensor(shape, rng, -2.0f, 2.0f), random_tensor({2}, rng, 0.5f, 1.5f),
        random_tensor({2}, rng)}},
      {"batch_norm2d training without affine",
       bn(true, false),
       {random_tensor(shape, rng, -2.0f, 2.0f)}},
      {"batch_norm2d eval",
       bn(false, true),
       {random_tensor(shape, rng, -2.0f, 2.0f), random_tensor({2}, rng, 0.5f, 1.5f),
        random_tensor({2}, rng)}},
      {"dropout p 0.3 (fixed seed)",
       [](const auto& in) {
         Rng mask_rng(99);  // the same mask every call
         return dropout(in[0], 0.3f, true, mask_rng);
       },
       {random_tensor(shape, rng)}},
      {"dropout eval is the identity",
       [](const auto& in) {
         Rng mask_rng(99);
         return dropout(in[0], 0.3f, false, mask_rng);
       },
       {random_tensor(shape, rng)}},
  };
  run_cases(cases);
}

TEST_CASE("nn: gradcheck losses", "[nn][gradcheck][loss]") {
  Rng rng(16);
  const Shape shape = {2, 1, 4, 5};
  auto binary = [&](const Shape& s) {
    Tensor t = Tensor::empty(s);
    for (int64_t i = 0; i < t.numel(); ++i) t.data()[i] = static_cast<float>(rng.below(2));
    return t;
  };
  Tensor mask = binary(shape);
  mask.data()[0] = 1.0f;  // at least one valid pixel
  const GradcheckOptions logits_only = {.checked = {true, false, false}};
  const GradcheckOptions logits_only_unmasked = {.checked = {true, false}};
  std::vector<Case> cases = {
      {"bce with logits",
       [](const auto& in) { return binary_cross_entropy_with_logits(in[0], in[1]); },
       {random_tensor(shape, rng, -4.0f, 4.0f), binary(shape)},
       logits_only_unmasked},
      {"bce with logits, soft targets",
       [](const auto& in) { return binary_cross_entropy_with_logits(in[0], in[1]); },
       {random_tensor(shape, rng, -4.0f, 4.0f), random_tensor(shape, rng, 0.0f, 1.0f)},
       logits_only_unmasked},
      {"bce with logits, valid mask",
       [](const auto& in) { return binary_cross_entropy_with_logits(in[0], in[1], in[2]); },
       {random_tensor(shape, rng, -4.0f, 4.0f), binary(shape), mask},
       logits_only},
      {"bce with logits, mask and pos_weight 2.5",
       [](const auto& in) { return binary_cross_entropy_with_logits(in[0], in[1], in[2], 2.5f); },
       {random_tensor(shape, rng, -4.0f, 4.0f), binary(shape), mask},
       logits_only},
      {"soft dice",
       [](const auto& in) { return soft_dice_loss(in[0], in[1]); },
       {random_tensor(shape, rng, -3.0f, 3.0f), binary(shape)},
       logits_only_unmasked},
      {"soft dice, valid mask, smooth 0.5",
       [](const auto& in) { return soft_dice_loss(in[0], in[1], in[2], 0.5f); },
       {random_tensor(shape, rng, -3.0f, 3.0f), binary(shape), mask},
       logits_only},
  };
  run_cases(cases);
}

TEST_CASE("nn: losses with no valid pixel give 0 and zero gradient", "[nn][loss]") {
  Tensor logits = Tensor::from_vector({1, 1, 2, 2}, {0.5f, -1.0f, 2.0f, 0.0f}, true);
  const Tensor target = Tensor::from_vector({1, 1, 2, 2}, {1, 0, 1, 0});
  const Tensor none_valid = Tensor::zeros({1, 1, 2, 2});
  for (int which = 0; which < 2; ++which) {
    logits.zero_grad();
    Tensor loss = which == 0 ? binary_cross_entropy_with_logits(logits, target, none_valid, 3.0f)
                             : soft_dice_loss(logits, target, none_valid, 1.0f);
    CHECK(loss.item() == 0.0f);
    loss.backward();
    for (float g : logits.grad_tensor().to_vector()) CHECK(g == 0.0f);
  }
}
