#include "nn/rng.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>
#include <numbers>

namespace roadfuse::nn {

void Rng::seed_with(uint64_t seed) {
  state_[0] = static_cast<uint32_t>(seed);
  for (int i = 1; i < 624; ++i)
    state_[i] = 1812433253u * (state_[i - 1] ^ (state_[i - 1] >> 30)) + static_cast<uint32_t>(i);
  index_ = 624;
  has_spare_ = false;
}

uint32_t Rng::next_u32() {
  if (index_ >= 624) {
    for (int i = 0; i < 624; ++i) {
      const uint32_t y = (state_[i] & 0x80000000u) | (state_[(i + 1) % 624] & 0x7fffffffu);
      state_[i] = state_[(i + 397) % 624] ^ (y >> 1) ^ ((y & 1u) ? 0x9908b0dfu : 0u);
    }
    index_ = 0;
  }
  uint32_t y = state_[index_++];
  y ^= y >> 11;
  y ^= (y << 7) & 0x9d2c5680u;
  y ^= (y << 15) & 0xefc60000u;
  y ^= y >> 18;
  return y;
}

float Rng::uniform(float from, float to) {
  const uint32_t bits = next_u32() & ((1u << 24) - 1);
  const float u = static_cast<float>(bits) * (1.0f / 16777216.0f);
  return u * (to - from) + from;
}

double Rng::normal(double mean, double stddev) {
  if (has_spare_) {
    has_spare_ = false;
    return mean + stddev * spare_;
  }
  // u1 in (0, 1] so the log is finite.
  const double u1 = 1.0 - (next_u32() >> 8) * (1.0 / 16777216.0);
  const double u2 = (next_u32() >> 8) * (1.0 / 16777216.0);
  const double r = std::sqrt(-2.0 * std::log(u1));
  spare_ = r * std::sin(2.0 * std::numbers::pi * u2);
  has_spare_ = true;
  return mean + stddev * r * std::cos(2.0 * std::numbers::pi * u2);
}

std::vector<uint32_t> Rng::state() const {
  std::vector<uint32_t> words(state_, state_ + 624);
  uint64_t spare_bits = 0;
  std::memcpy(&spare_bits, &spare_, sizeof spare_bits);
  words.push_back(static_cast<uint32_t>(index_));
  words.push_back(has_spare_ ? 1u : 0u);
  words.push_back(static_cast<uint32_t>(spare_bits >> 32));
  words.push_back(static_cast<uint32_t>(spare_bits & 0xffffffffu));
  return words;
}

void Rng::set_state(const std::vector<uint32_t>& words) {
  if (words.size() != kStateWords)
    throw std::invalid_argument("Rng::set_state: expected " + std::to_string(kStateWords) +
                                " words, got " + std::to_string(words.size()));
  if (words[624] > 624 || words[625] > 1)
    throw std::invalid_argument("Rng::set_state: position " + std::to_string(words[624]) +
                                " or spare flag " + std::to_string(words[625]) + " out of range");
  std::copy(words.begin(), words.begin() + 624, state_);
  index_ = static_cast<int>(words[624]);
  has_spare_ = words[625] == 1;
  const uint64_t spare_bits = (static_cast<uint64_t>(words[626]) << 32) | words[627];
  std::memcpy(&spare_, &spare_bits, sizeof spare_);
}

uint32_t Rng::below(uint32_t n) {
  // Rejection sampling keeps it unbiased.
  const uint32_t limit = UINT32_MAX - UINT32_MAX % n;
  uint32_t v;
  do v = next_u32();
  while (v >= limit);
  return v % n;
}

}  // namespace roadfuse::nn
