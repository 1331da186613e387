#pragma once
// safetensors files (https://github.com/huggingface/safetensors), the checkpoint format.
//
// Layout: an 8-byte little-endian header length N, N bytes of JSON, then the raw little-endian
// tensor data. The header maps each name to {"dtype", "shape", "data_offsets": [begin, end]}
// (offsets into the data area) plus an optional "__metadata__" object of string -> string.
// We write as the reference implementation does: "__metadata__" first (omitted when empty),
// tensors in sorted name order, packed back to back, the header padded with spaces to a
// multiple of 8 bytes; every tensor is "F32".
//
// Loading validates the whole file before returning anything and throws std::runtime_error
// naming the file and the tensor or field: a file shorter than 8 bytes, a header length beyond
// the file or above 100 MB, a header that is not a JSON object or has duplicate keys, an entry
// that is not an object or has unknown fields, an unsupported dtype, a rank above 4, a shape
// whose size disagrees with its offsets, offsets out of range or overlapping, and a data area
// with holes or trailing bytes.
//
// Accepted dtypes: F32 as is; F64, F16, BF16, I64, I32, I16, I8, U8 and BOOL converted to
// float32 (integers only when they are exactly representable, |v| <= 2^24).
#include <map>
#include <string>
#include <string_view>

#include "nn/tensor.h"

namespace roadfuse::nn {

struct SafetensorsFile {
  std::map<std::string, Tensor> tensors;
  std::map<std::string, std::string> metadata;
  std::map<std::string, std::string> dtypes;  // each tensor's dtype in the file ("F32", ...)
};

// The file's bytes. Throws std::invalid_argument on an undefined tensor, an empty name or the
// reserved name "__metadata__".
std::string serialize_safetensors(const std::map<std::string, Tensor>& tensors,
                                  const std::map<std::string, std::string>& metadata = {});

// serialize_safetensors, written with write_file_atomic: on failure (e.g. a directory that does
// not exist) it throws naming the path, and a previous file at `path` is left intact.
void save_safetensors(const std::string& path, const std::map<std::string, Tensor>& tensors,
                      const std::map<std::string, std::string>& metadata = {});

// Parses and validates a whole file image; `source` names it in error messages.
SafetensorsFile parse_safetensors(std::string_view bytes, const std::string& source);

SafetensorsFile load_safetensors(const std::string& path);

}  // namespace roadfuse::nn
