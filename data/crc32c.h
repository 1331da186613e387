#pragma once
// CRC-32C (Castagnoli, polynomial 0x1EDC6F41, reflected; the checksum of iSCSI, ext4 and
// SSE4.2's crc32 instruction): the per-record checksum of the training cache (data/cache.h).
// crc32c uses the SSE4.2 instruction when the CPU has it and the portable slicing-by-8 table code
// otherwise; both give the same value. Known values: "123456789" -> 0xE3069283, 32 zero bytes
// -> 0x8A9136AA (RFC 3720, B.4).
#include <cstddef>
#include <cstdint>

namespace roadfuse::data {

// The CRC-32C of `size` bytes. `crc` continues a previous value: crc32c(b, m + n) ==
// crc32c(b + m, n, crc32c(b, m)).
uint32_t crc32c(const void* data, std::size_t size, uint32_t crc = 0);
// The table code alone (the test oracle of the instruction path).
uint32_t crc32c_portable(const void* data, std::size_t size, uint32_t crc = 0);
// Whether crc32c runs the SSE4.2 instruction on this CPU.
bool crc32c_hardware();

}  // namespace roadfuse::data
