#include <catch2/catch.hpp>

#include <limits>
#include <vector>

#include "nn/finite.h"
#include "nn/tensor.h"

using namespace roadfuse::nn;

TEST_CASE("nn: non-finite values are found and named, in weights and in gradients", "[nn][finite]") {
  // Past one Eigen block (2^14) so the block scan and the scalar search both run.
  std::vector<float> v(40000, 1.0f);
  CHECK(non_finite_value(v.data(), static_cast<int64_t>(v.size())).empty());
  v[20001] = std::numeric_limits<float>::quiet_NaN();
  CHECK(non_finite_value(v.data(), static_cast<int64_t>(v.size())) == "NaN at index 20001");
  v[20001] = -std::numeric_limits<float>::infinity();
  CHECK(non_finite_value(v.data(), static_cast<int64_t>(v.size())) == "-inf at index 20001");

  Tensor good = Tensor::zeros({2, 3});
  Tensor bad = Tensor::zeros({4});
  bad.data()[2] = std::numeric_limits<float>::infinity();
  NamedTensors named = {{"a.weight", good}, {"b.bias", bad}};
  CHECK(first_non_finite(named) == "'b.bias' holds +inf at index 2");
  CHECK(first_non_finite(NamedTensors{{"a.weight", good}}).empty());

  // Gradients: a parameter without one is skipped; a bad one is named like a weight.
  Tensor w = Tensor::zeros({3}, true);
  Tensor u = Tensor::zeros({5}, true);
  NamedTensors params = {{"w", w}, {"u", u}};
  CHECK(first_non_finite_gradient(params).empty());
  u.grad()[4] = std::numeric_limits<float>::quiet_NaN();
  CHECK(first_non_finite_gradient(params) == "'u' holds NaN at index 4");
  w.grad()[0] = std::numeric_limits<float>::infinity();
  CHECK(first_non_finite_gradient(params) == "'w' holds +inf at index 0");
}
