// CRC-32C against the published check values, and TFRecord's mask.
#include <catch2/catch.hpp>

#include <string>

#include "nn/crc32c.h"

using namespace roadfuse;

TEST_CASE("crc32c: the published check values", "[nn][crc32c]") {
  // The catalogue's check value of CRC-32/ISCSI, and RFC 3720 appendix B.4.
  CHECK(nn::crc32c(std::string("123456789")) == 0xE3069283u);
  CHECK(nn::crc32c(std::string(32, '\0')) == 0x8A9136AAu);
  CHECK(nn::crc32c(std::string(32, '\xff')) == 0x62A8AB43u);
  std::string ascending, descending;
  for (int i = 0; i < 32; ++i) {
    ascending.push_back(static_cast<char>(i));
    descending.push_back(static_cast<char>(31 - i));
  }
  CHECK(nn::crc32c(ascending) == 0x46DD794Eu);
  CHECK(nn::crc32c(descending) == 0x113FDB5Cu);
  CHECK(nn::crc32c(std::string()) == 0u);
}

TEST_CASE("crc32c: a value continues over split input", "[nn][crc32c]") {
  const std::string text = "The quick brown fox jumps over the lazy dog";
  for (std::size_t split = 0; split <= text.size(); split += 7)
    CHECK(nn::crc32c(text.substr(split), nn::crc32c(text.substr(0, split))) == nn::crc32c(text));
  CHECK(nn::crc32c(text) == 0x22620404u);
}

TEST_CASE("crc32c: TFRecord's mask and its inverse", "[nn][crc32c]") {
  // The mask of 0 is the constant alone; rotating right by 15 moves the low 15 bits to the top.
  CHECK(nn::mask_crc32c(0) == 0xa282ead8u);
  CHECK(nn::mask_crc32c(1) == (0x00020000u + 0xa282ead8u));
  CHECK(nn::mask_crc32c(0x8000u) == (1u + 0xa282ead8u));
  for (uint32_t v : {0u, 1u, 0xE3069283u, 0xffffffffu, 0x12345678u})
    CHECK(nn::unmask_crc32c(nn::mask_crc32c(v)) == v);
}
