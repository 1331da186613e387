#pragma once
// CRC-32C (Castagnoli: polynomial 0x1EDC6F41, bit-reflected, initial and final XOR 0xFFFFFFFF),
// table-driven, and the masked form TFRecord files store (TensorBoard's event files,
// eval/tensorboard.h). Known values: "123456789" -> 0xE3069283; 32 zero bytes -> 0x8A9136AA
// (RFC 3720, B.4).
#include <cstddef>
#include <cstdint>
#include <string_view>

namespace roadfuse::nn {

// The CRC-32C of `size` bytes; `crc` continues a previous value:
// crc32c(b, m + n) == crc32c(b + m, n, crc32c(b, m)).
uint32_t crc32c(const void* data, std::size_t size, uint32_t crc = 0);
inline uint32_t crc32c(std::string_view bytes, uint32_t crc = 0) {
  return crc32c(bytes.data(), bytes.size(), crc);
}

// TFRecord's mask: ((crc >> 15) | (crc << 17)) + 0xa282ead8, so that a CRC of data that itself
// holds CRCs stays well distributed.
inline uint32_t mask_crc32c(uint32_t crc) { return ((crc >> 15) | (crc << 17)) + 0xa282ead8u; }
inline uint32_t unmask_crc32c(uint32_t masked) {
  const uint32_t rot = masked - 0xa282ead8u;
  return (rot >> 17) | (rot << 15);
}

}  // namespace roadfuse::nn
