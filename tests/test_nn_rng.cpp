// nn::Rng: the reference mt19937 stream and the state export that checkpoints use.
#include <catch2/catch.hpp>
#include <vector>

#include "nn/rng.h"

using roadfuse::nn::Rng;

TEST_CASE("nn: Rng is mt19937 and its state round-trips mid-stream", "[nn][rng]") {
  // std::mt19937's 10000th output for the default seed 5489 is 4123659995 (C++11 [rand.predef]).
  Rng reference(5489);
  uint32_t v = 0;
  for (int i = 0; i < 10000; ++i) v = reference.next_u32();
  CHECK(v == 4123659995u);

  Rng a(7);
  for (int i = 0; i < 700; ++i) a.next_u32();  // past one regeneration of the 624 words
  a.normal();                                  // leaves a Box-Muller spare pending
  const std::vector<uint32_t> saved = a.state();
  REQUIRE(saved.size() == Rng::kStateWords);
  std::vector<double> expected;
  for (int i = 0; i < 5; ++i) expected.push_back(a.normal());
  for (int i = 0; i < 1000; ++i) expected.push_back(a.uniform());

  Rng b(12345);  // another seed: everything must come from the state
  b.set_state(saved);
  std::vector<double> got;
  for (int i = 0; i < 5; ++i) got.push_back(b.normal());
  for (int i = 0; i < 1000; ++i) got.push_back(b.uniform());
  CHECK(got == expected);
  CHECK(b.state() == a.state());

  CHECK_THROWS_WITH(b.set_state(std::vector<uint32_t>(10, 0)), Catch::Contains("628 words"));
  std::vector<uint32_t> bad = saved;
  bad[624] = 625;
  CHECK_THROWS_WITH(b.set_state(bad), Catch::Contains("out of range"));
}
