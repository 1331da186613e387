// libFuzzer target: nn::parse_safetensors on arbitrary bytes (the in-memory form of
// load_safetensors). An accepted file must serialize again and parse back to the same tensors.
#include <cstring>
#include <exception>

#include "nn/safetensors.h"
#include "tests/fuzz/fuzz_common.h"

using namespace roadfuse;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  nn::SafetensorsFile file;
  try {
    file = nn::parse_safetensors(bytes, "fuzz.safetensors");
  } catch (const std::exception&) {
    return 0;  // rejected: expected
  }
  for (const auto& [name, t] : file.tensors) {
    if (!t.defined()) fuzz::invariant_failed("accepted tensor is undefined");
    if (t.numel() != nn::numel_of(t.shape())) fuzz::invariant_failed("numel != shape product");
    if (file.dtypes.count(name) != 1) fuzz::invariant_failed("tensor without a dtype");
  }
  // Round trip. Names the writer refuses ("" or "__metadata__") must not have been accepted.
  std::string again;
  try {
    again = nn::serialize_safetensors(file.tensors, file.metadata);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "serialize: %s\n", e.what());
    fuzz::invariant_failed("an accepted file does not serialize");
  }
  nn::SafetensorsFile back = nn::parse_safetensors(again, "roundtrip.safetensors");
  if (back.tensors.size() != file.tensors.size() || back.metadata != file.metadata)
    fuzz::invariant_failed("round trip changed the tensor set or the metadata");
  for (const auto& [name, t] : file.tensors) {
    const auto it = back.tensors.find(name);
    if (it == back.tensors.end() || it->second.shape() != t.shape())
      fuzz::invariant_failed("round trip changed a tensor's name or shape");
    if (t.numel() > 0 &&
        std::memcmp(it->second.data(), t.data(), sizeof(float) * static_cast<size_t>(t.numel())) != 0)
      fuzz::invariant_failed("round trip changed a tensor's values");
  }
  return 0;
}
