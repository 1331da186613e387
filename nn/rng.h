#pragma once
// Our own seeded RNG: mt19937 (32-bit) with PyTorch's float conversions, so numbers never depend
// on the C++ standard library's distributions.
#include <cstdint>
#include <vector>

namespace roadfuse::nn {

class Rng {
 public:
  explicit Rng(uint64_t seed = 0) { seed_with(seed); }
  void seed_with(uint64_t seed);
  uint32_t next_u32();
  // Uniform in [from, to): 24 random bits, as torch's uniform_ for float32.
  float uniform(float from = 0.0f, float to = 1.0f);
  // Standard normal by Box-Muller on doubles.
  double normal(double mean = 0.0, double stddev = 1.0);
  // Uniform integer in [0, n).
  uint32_t below(uint32_t n);

  // The whole generator state as 628 words (the 624 state words, the position, the Box-Muller
  // spare flag and its double's two halves), so a resumed run continues the same stream.
  // set_state throws std::invalid_argument on a wrong length or position.
  static constexpr std::size_t kStateWords = 628;
  std::vector<uint32_t> state() const;
  void set_state(const std::vector<uint32_t>& words);

 private:
  uint32_t state_[624];
  int index_ = 624;
  bool has_spare_ = false;
  double spare_ = 0.0;
};

}  // namespace roadfuse::nn
