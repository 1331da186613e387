#pragma once
// A stable 64-bit hash (FNV-1a) for seeds and cache keys: unlike std::hash it is the same on
// every platform, compiler and run, so seeds derived from it and cache folders named by it are too.
#include <cstdint>
#include <string>
#include <string_view>

namespace roadfuse::data {

inline uint64_t fnv1a64(std::string_view bytes, uint64_t hash = 0xcbf29ce484222325ull) {
  for (const unsigned char c : bytes) {
    hash ^= c;
    hash *= 0x100000001b3ull;
  }
  return hash;
}

// nn::Rng keeps 32 bits of its seed, so fold both halves of the hash into them.
inline uint64_t seed_from_key(std::string_view key) {
  const uint64_t h = fnv1a64(key);
  return (h ^ (h >> 32)) & 0xffffffffull;
}

inline std::string hex64(uint64_t value) {
  static const char* digits = "0123456789abcdef";
  std::string out(16, '0');
  for (int i = 15; i >= 0; --i, value >>= 4) out[i] = digits[value & 0xf];
  return out;
}

}  // namespace roadfuse::data
