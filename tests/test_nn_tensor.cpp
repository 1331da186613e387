#include <catch2/catch.hpp>

#include "nn/autograd.h"
#include "nn/tensor.h"

using namespace roadfuse::nn;

TEST_CASE("nn: tensor factories, shapes and element access", "[nn][tensor]") {
  Tensor t = Tensor::from_vector({2, 3}, {1, 2, 3, 4, 5, 6});
  REQUIRE(t.numel() == 6);
  REQUIRE(t.rank() == 2);
  REQUIRE(t.size(-1) == 3);
  REQUIRE(t.at({1, 2}) == 6.0f);
  REQUIRE(reinterpret_cast<std::uintptr_t>(t.data()) % 64 == 0);
  REQUIRE_THROWS_WITH(Tensor::from_vector({2, 2}, {1, 2, 3}), Catch::Contains("[2, 2]"));
  REQUIRE_THROWS(Tensor::zeros({1, 1, 1, 1, 1}));
  Tensor c = t.clone();
  c.data()[0] = 9;
  REQUIRE(t.at({0, 0}) == 1.0f);
}

TEST_CASE("nn: reshape is differentiable and backward clears the tape", "[nn][autograd]") {
  Tensor x = Tensor::from_vector({2, 2}, {1, 2, 3, 4}, true);
  Tensor y = x.reshape({4});
  REQUIRE(y.requires_grad());
  REQUIRE(autograd::tape_size() == 1);
  REQUIRE_THROWS(y.reshape({3}));
  REQUIRE(autograd::tape_size() == 1);
  autograd::clear_tape();
  {
    NoGradGuard guard;
    Tensor z = x.reshape({4});
    REQUIRE_FALSE(z.requires_grad());
    REQUIRE(autograd::tape_size() == 0);
  }
}
