#include "nn/safetensors.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <set>
#include <stdexcept>
#include <vector>

#include <nlohmann/json.hpp>

#include "nn/atomic_file.h"

namespace roadfuse::nn {

static_assert(std::endian::native == std::endian::little,
              "safetensors data is little-endian; this code copies it as is");

namespace {

constexpr uint64_t kMaxHeaderBytes = 100'000'000;  // the reference implementation's limit
constexpr char kMetadataKey[] = "__metadata__";

struct DtypeInfo {
  const char* name;
  std::size_t itemsize;
};
constexpr DtypeInfo kDtypes[] = {{"F32", 4}, {"F64", 8}, {"F16", 2}, {"BF16", 2}, {"I64", 8},
                                 {"I32", 4}, {"I16", 2}, {"I8", 1},  {"U8", 1},   {"BOOL", 1}};

const DtypeInfo* find_dtype(const std::string& name) {
  for (const auto& d : kDtypes)
    if (name == d.name) return &d;
  return nullptr;
}

std::string supported_dtypes() {
  std::string s;
  for (const auto& d : kDtypes) s += std::string(s.empty() ? "" : ", ") + d.name;
  return s;
}

float half_to_float(uint16_t h) {
  const uint32_t sign = static_cast<uint32_t>(h & 0x8000u) << 16;
  const uint32_t exponent = (h >> 10) & 0x1fu;
  const uint32_t mantissa = h & 0x3ffu;
  float magnitude;
  if (exponent == 0) {
    magnitude = std::ldexp(static_cast<float>(mantissa), -24);  // zero or subnormal
  } else if (exponent == 31) {
    magnitude = mantissa ? std::numeric_limits<float>::quiet_NaN()
                         : std::numeric_limits<float>::infinity();
  } else {
    magnitude = std::ldexp(static_cast<float>(mantissa | 0x400u), static_cast<int>(exponent) - 25);
  }
  const uint32_t bits = std::bit_cast<uint32_t>(magnitude) | sign;
  return std::bit_cast<float>(bits);
}

template <class T>
T load_le(const char* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}

// Converts `count` items of `dtype` at `src` into float; false if an integer is not exact.
bool convert_to_float(const std::string& dtype, const char* src, int64_t count, float* dst) {
  auto integers = [&](auto tag) {
    using T = decltype(tag);
    for (int64_t i = 0; i < count; ++i) {
      const T v = load_le<T>(src + i * static_cast<int64_t>(sizeof(T)));
      if constexpr (sizeof(T) >= 4) {
        constexpr int64_t kExact = int64_t{1} << 24;
        if (static_cast<int64_t>(v) > kExact || static_cast<int64_t>(v) < -kExact) return false;
      }
      dst[i] = static_cast<float>(v);
    }
    return true;
  };
  if (dtype == "F32") {
    if (count > 0) std::memcpy(dst, src, static_cast<std::size_t>(count) * 4);
  } else if (dtype == "F64") {
    for (int64_t i = 0; i < count; ++i) dst[i] = static_cast<float>(load_le<double>(src + i * 8));
  } else if (dtype == "F16") {
    for (int64_t i = 0; i < count; ++i) dst[i] = half_to_float(load_le<uint16_t>(src + i * 2));
  } else if (dtype == "BF16") {
    for (int64_t i = 0; i < count; ++i)
      dst[i] = std::bit_cast<float>(static_cast<uint32_t>(load_le<uint16_t>(src + i * 2)) << 16);
  } else if (dtype == "I64") {
    return integers(int64_t{});
  } else if (dtype == "I32") {
    return integers(int32_t{});
  } else if (dtype == "I16") {
    return integers(int16_t{});
  } else if (dtype == "I8") {
    return integers(int8_t{});
  } else if (dtype == "U8") {
    return integers(uint8_t{});
  } else if (dtype == "BOOL") {
    for (int64_t i = 0; i < count; ++i) {
      const uint8_t v = load_le<uint8_t>(src + i);
      if (v > 1) return false;
      dst[i] = v;
    }
  }
  return true;
}

// Raises on duplicate keys in any JSON object; nlohmann would silently keep the last one.
struct DuplicateKeyFinder {
  std::vector<std::set<std::string>> open_objects;
  std::string duplicate;
  bool operator()(int, nlohmann::json::parse_event_t event, nlohmann::json& parsed) {
    using E = nlohmann::json::parse_event_t;
    switch (event) {
      case E::object_start:
      case E::array_start:
        open_objects.emplace_back();
        break;
      case E::object_end:
      case E::array_end:
        if (!open_objects.empty()) open_objects.pop_back();
        break;
      case E::key:
        if (!open_objects.empty() && !open_objects.back().insert(parsed.get<std::string>()).second &&
            duplicate.empty())
          duplicate = parsed.get<std::string>();
        break;
      case E::value:
        break;
    }
    return true;
  }
};

uint64_t unsigned_value(const nlohmann::json& v, const std::string& where) {
  if (!v.is_number_unsigned())
    throw std::runtime_error(where + ": expected a non-negative integer, got " + v.dump());
  return v.get<uint64_t>();
}

struct Entry {
  std::string name;
  std::string dtype;
  Shape shape;
  uint64_t begin = 0, end = 0;
};

}  // namespace

std::string serialize_safetensors(const std::map<std::string, Tensor>& tensors,
                                  const std::map<std::string, std::string>& metadata) {
  nlohmann::ordered_json header = nlohmann::ordered_json::object();
  if (!metadata.empty()) {
    nlohmann::ordered_json meta = nlohmann::ordered_json::object();
    for (const auto& [key, value] : metadata) meta[key] = value;
    header[kMetadataKey] = meta;
  }
  uint64_t offset = 0;
  for (const auto& [name, t] : tensors) {
    if (name.empty()) throw std::invalid_argument("safetensors: a tensor has an empty name");
    if (name == kMetadataKey)
      throw std::invalid_argument("safetensors: '__metadata__' is reserved, not a tensor name");
    if (!t.defined()) throw std::invalid_argument("safetensors: tensor '" + name + "' is undefined");
    const uint64_t bytes = static_cast<uint64_t>(t.numel()) * sizeof(float);
    header[name] = {{"dtype", "F32"}, {"shape", t.shape()}, {"data_offsets", {offset, offset + bytes}}};
    offset += bytes;
  }
  std::string json;
  try {
    json = header.dump();
  } catch (const nlohmann::json::exception& e) {
    throw std::invalid_argument(std::string("safetensors: a name or metadata value is not UTF-8: ") +
                                e.what());
  }
  json.append((8 - json.size() % 8) % 8, ' ');
  std::string out;
  out.reserve(8 + json.size() + offset);
  const uint64_t n = json.size();
  out.append(reinterpret_cast<const char*>(&n), 8);
  out += json;
  for (const auto& [name, t] : tensors)
    if (t.numel() > 0)
      out.append(reinterpret_cast<const char*>(t.data()), static_cast<std::size_t>(t.numel()) * 4);
  return out;
}

void save_safetensors(const std::string& path, const std::map<std::string, Tensor>& tensors,
                      const std::map<std::string, std::string>& metadata) {
  std::string bytes;
  try {
    bytes = serialize_safetensors(tensors, metadata);
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(path + ": " + e.what());
  }
  write_file_atomic(path, bytes);
}

SafetensorsFile parse_safetensors(std::string_view bytes, const std::string& source) {
  auto fail = [&](const std::string& what) -> std::runtime_error {
    return std::runtime_error(source + ": " + what);
  };
  if (bytes.size() < 8)
    throw fail("file is " + std::to_string(bytes.size()) +
               " bytes, shorter than the 8-byte header length of a safetensors file");
  const uint64_t header_size = load_le<uint64_t>(bytes.data());
  if (header_size > kMaxHeaderBytes)
    throw fail("header length " + std::to_string(header_size) + " exceeds the limit of " +
               std::to_string(kMaxHeaderBytes) + " bytes");
  if (header_size > bytes.size() - 8)
    throw fail("header length " + std::to_string(header_size) + " exceeds the " +
               std::to_string(bytes.size() - 8) + " bytes after the length field (truncated file?)");
  const std::string_view header_text = bytes.substr(8, header_size);
  if (header_text.empty() || header_text.front() != '{')
    throw fail("header does not start with '{'");

  DuplicateKeyFinder duplicates;
  nlohmann::json header;
  try {
    header = nlohmann::json::parse(header_text.begin(), header_text.end(),
                                   std::ref(duplicates));
  } catch (const nlohmann::json::exception& e) {
    throw fail(std::string("header is not valid JSON: ") + e.what());
  }
  if (!duplicates.duplicate.empty())
    throw fail("header: duplicate key '" + duplicates.duplicate + "'");
  if (!header.is_object()) throw fail("header: expected a JSON object");

  const uint64_t data_size = bytes.size() - 8 - header_size;
  const char* data = bytes.data() + 8 + header_size;

  SafetensorsFile file;
  std::vector<Entry> entries;
  for (const auto& [name, info] : header.items()) {
    if (name == kMetadataKey) {
      if (!info.is_object()) throw fail("__metadata__: expected an object of strings");
      for (const auto& [key, value] : info.items()) {
        if (!value.is_string())
          throw fail("__metadata__ key '" + key + "': expected a string, got " + value.dump());
        file.metadata[key] = value.get<std::string>();
      }
      continue;
    }
    const std::string where = "tensor '" + name + "'";
    if (!info.is_object()) throw fail(where + ": expected an object, got " + info.dump());
    for (const auto& [field, unused] : info.items())
      if (field != "dtype" && field != "shape" && field != "data_offsets")
        throw fail(where + ": unknown field '" + field + "'");
    for (const char* field : {"dtype", "shape", "data_offsets"})
      if (!info.contains(field)) throw fail(where + ": missing field '" + std::string(field) + "'");

    Entry e;
    e.name = name;
    if (!info["dtype"].is_string())
      throw fail(where + ": dtype: expected a string, got " + info["dtype"].dump());
    e.dtype = info["dtype"].get<std::string>();
    const DtypeInfo* dtype = find_dtype(e.dtype);
    if (!dtype)
      throw fail(where + ": unsupported dtype '" + e.dtype + "' (supported: " + supported_dtypes() +
                 ")");

    const auto& shape = info["shape"];
    if (!shape.is_array()) throw fail(where + ": shape: expected an array, got " + shape.dump());
    if (shape.size() > 4)
      throw fail(where + ": shape " + shape.dump() + " has rank " + std::to_string(shape.size()) +
                 ", at most 4 is supported");
    // numel * itemsize, capped just above the data size so the product cannot overflow.
    const std::string shape_where = source + ": " + where + ": shape";
    uint64_t nbytes = dtype->itemsize;
    const uint64_t cap = data_size + 1;
    for (const auto& dim_json : shape) {
      const uint64_t dim = unsigned_value(dim_json, shape_where);
      if (dim > static_cast<uint64_t>(std::numeric_limits<int64_t>::max()))
        throw fail(where + ": shape dimension " + std::to_string(dim) + " is too large");
      e.shape.push_back(static_cast<int64_t>(dim));
      nbytes = (dim != 0 && nbytes > cap / dim) ? cap : std::min(nbytes * dim, cap);
    }

    const auto& offsets = info["data_offsets"];
    if (!offsets.is_array() || offsets.size() != 2)
      throw fail(where + ": data_offsets: expected [begin, end], got " + offsets.dump());
    const std::string offsets_where = source + ": " + where + ": data_offsets";
    e.begin = unsigned_value(offsets[0], offsets_where);
    e.end = unsigned_value(offsets[1], offsets_where);
    if (e.begin > e.end)
      throw fail(where + ": data_offsets [" + std::to_string(e.begin) + ", " +
                 std::to_string(e.end) + "]: begin is after end");
    if (e.end > data_size)
      throw fail(where + ": data_offsets [" + std::to_string(e.begin) + ", " +
                 std::to_string(e.end) + "] out of range: the data area has " +
                 std::to_string(data_size) + " bytes");
    if (nbytes != e.end - e.begin)
      throw fail(where + ": shape " + shape.dump() + " of " + e.dtype + " needs " +
                 (nbytes == cap ? std::string("more bytes than the file has")
                                : std::to_string(nbytes) + " bytes") +
                 ", but data_offsets span " + std::to_string(e.end - e.begin) + " bytes");
    entries.push_back(std::move(e));
  }

  // The tensors must tile the data area exactly: no overlaps, no holes, no trailing bytes.
  std::vector<const Entry*> by_offset;
  for (const auto& e : entries) by_offset.push_back(&e);
  std::sort(by_offset.begin(), by_offset.end(), [](const Entry* a, const Entry* b) {
    return a->begin != b->begin ? a->begin < b->begin : a->end < b->end;
  });
  uint64_t cursor = 0;
  const Entry* previous = nullptr;
  for (const Entry* e : by_offset) {
    if (e->begin < cursor)
      throw fail("tensor '" + e->name + "': data_offsets [" + std::to_string(e->begin) + ", " +
                 std::to_string(e->end) + "] overlap tensor '" + previous->name + "'");
    if (e->begin > cursor)
      throw fail("tensor '" + e->name + "': data_offsets begin at " + std::to_string(e->begin) +
                 ", leaving a hole in the data area after byte " + std::to_string(cursor));
    cursor = e->end;
    previous = e;
  }
  if (cursor != data_size)
    throw fail("the data area has " + std::to_string(data_size) + " bytes but the tensors cover " +
               std::to_string(cursor) + " (trailing bytes)");

  for (const auto& e : entries) {
    Tensor t = Tensor::empty(e.shape);
    if (!convert_to_float(e.dtype, data + e.begin, t.numel(), t.data()))
      throw fail("tensor '" + e.name + "': " + e.dtype +
                 " values that float32 cannot hold exactly (integers beyond 2^24, or bools not 0/1)");
    file.dtypes[e.name] = e.dtype;
    file.tensors.emplace(e.name, std::move(t));
  }
  return file;
}

SafetensorsFile load_safetensors(const std::string& path) {
  const std::string bytes = read_file(path);
  return parse_safetensors(bytes, path);
}

}  // namespace roadfuse::nn
