#include "data/pointcloud.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <limits>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <sstream>
#include <stdexcept>

#include "nn/atomic_file.h"

namespace roadfuse::data {

namespace {

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::string lowercase(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

struct PcdField {
  std::string name;
  int size = 4;
  char type = 'F';
  int count = 1;
  size_t offset = 0;  // bytes from the start of a binary record
  size_t column = 0;  // token index in an ascii record
};

struct PcdHeader {
  std::vector<PcdField> fields;
  size_t points = 0;
  std::string data;
  size_t record_bytes = 0;
  size_t record_tokens = 0;
};

// COUNT beyond this is no point cloud field (keeps record sizes far from overflow).
constexpr size_t kMaxPcdFieldCount = 1 << 20;

[[noreturn]] void pcd_error(const std::string& path, const std::string& what) {
  throw std::runtime_error(path + ": PCD " + what);
}

size_t parse_count(const std::string& path, const std::string& key, const std::string& token) {
  char* end = nullptr;
  errno = 0;
  const long long value = std::strtoll(token.c_str(), &end, 10);
  if (end == token.c_str() || *end != '\0' || value < 0 || errno == ERANGE)
    pcd_error(path, "header field '" + key + "': expected a non-negative integer, got '" + token + "'");
  return static_cast<size_t>(value);
}

// Parses the header; `body_offset` is set to the first byte after the DATA line.
PcdHeader parse_pcd_header(const std::string& path, const std::string& bytes, size_t& body_offset) {
  PcdHeader header;
  std::vector<std::string> sizes, types, counts;
  size_t width = 0, height = 1;
  bool have_points = false, have_width = false;
  size_t pos = 0;
  while (true) {
    if (pos >= bytes.size()) pcd_error(path, "header: no DATA line");
    size_t eol = bytes.find('\n', pos);
    if (eol == std::string::npos) eol = bytes.size();
    std::string line = bytes.substr(pos, eol - pos);
    pos = eol + 1;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    std::istringstream in(line);
    std::string key;
    in >> key;
    std::vector<std::string> values;
    for (std::string t; in >> t;) values.push_back(t);
    if (key == "FIELDS" || key == "COLUMNS") {
      for (const auto& v : values) header.fields.push_back({v});
    } else if (key == "SIZE") {
      sizes = values;
    } else if (key == "TYPE") {
      types = values;
    } else if (key == "COUNT") {
      counts = values;
    } else if (key == "WIDTH" && !values.empty()) {
      width = parse_count(path, key, values[0]);
      have_width = true;
    } else if (key == "HEIGHT" && !values.empty()) {
      height = parse_count(path, key, values[0]);
    } else if (key == "POINTS" && !values.empty()) {
      header.points = parse_count(path, key, values[0]);
      have_points = true;
    } else if (key == "DATA") {
      header.data = values.empty() ? "" : lowercase(values[0]);
      break;
    }
    // VERSION, VIEWPOINT and unknown keys carry nothing we need.
  }
  body_offset = pos;
  if (header.fields.empty()) pcd_error(path, "header: missing FIELDS");
  const size_t n = header.fields.size();
  if (sizes.size() != n)
    pcd_error(path, "header field 'SIZE': expected " + std::to_string(n) + " values, got " +
                        std::to_string(sizes.size()));
  if (types.size() != n)
    pcd_error(path, "header field 'TYPE': expected " + std::to_string(n) + " values, got " +
                        std::to_string(types.size()));
  if (!counts.empty() && counts.size() != n)
    pcd_error(path, "header field 'COUNT': expected " + std::to_string(n) + " values, got " +
                        std::to_string(counts.size()));
  size_t offset = 0, column = 0;
  for (size_t i = 0; i < n; ++i) {
    PcdField& f = header.fields[i];
    const size_t size = parse_count(path, "SIZE", sizes[i]);
    if (size != 1 && size != 2 && size != 4 && size != 8)
      pcd_error(path, "header field 'SIZE': expected 1, 2, 4 or 8 bytes for '" + f.name + "', got '" +
                          sizes[i] + "'");
    f.size = static_cast<int>(size);
    if (types[i].size() != 1 || std::string("FIU").find(types[i][0]) == std::string::npos)
      pcd_error(path, "header field 'TYPE': expected F, I or U for '" + f.name + "', got '" +
                          types[i] + "'");
    f.type = types[i][0];
    const size_t count = counts.empty() ? 1 : parse_count(path, "COUNT", counts[i]);
    if (count < 1 || count > kMaxPcdFieldCount)
      pcd_error(path, "header field 'COUNT': expected 1.." + std::to_string(kMaxPcdFieldCount) +
                          " for '" + f.name + "', got '" + counts[i] + "'");
    f.count = static_cast<int>(count);
    f.offset = offset;
    f.column = column;
    offset += static_cast<size_t>(f.size) * f.count;
    column += f.count;
  }
  header.record_bytes = offset;
  header.record_tokens = column;
  // WIDTH * HEIGHT, overflow-safe; POINTS must agree with it when both are given (PCD v0.7).
  bool have_area = false;
  size_t area = 0;
  if (have_width) {
    if (height != 0 && width > std::numeric_limits<size_t>::max() / height)
      pcd_error(path, "header fields 'WIDTH' x 'HEIGHT': " + std::to_string(width) + " x " +
                          std::to_string(height) + " overflows");
    area = width * height;
    have_area = true;
  }
  if (!have_points) {
    if (!have_area) pcd_error(path, "header: missing POINTS (and WIDTH)");
    header.points = area;
  } else if (have_area && area != header.points) {
    pcd_error(path, "header field 'POINTS': " + std::to_string(header.points) +
                        " but WIDTH x HEIGHT = " + std::to_string(width) + " x " +
                        std::to_string(height) + " = " + std::to_string(area));
  }
  return header;
}

std::string describe(float value) {
  if (std::isnan(value)) return "nan";
  if (std::isinf(value)) return value > 0 ? "inf" : "-inf";
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%g", double(value));
  return buffer;
}

// Every point must be finite and plausible for a vehicle LiDAR (bounds in pointcloud.h).
void check_points(const std::string& path, const PointCloud& cloud) {
  static const char* names[4] = {"x", "y", "z", "intensity"};
  for (size_t p = 0; p < cloud.size(); ++p)
    for (int s = 0; s < 4; ++s) {
      const float value = cloud.xyzi[4 * p + s];
      const float bound = s < 3 ? kMaxPointCoordinate : kMaxPointIntensity;
      if (!std::isfinite(value))
        throw std::runtime_error(path + ": point " + std::to_string(p) + ": " + names[s] + " is " +
                                 describe(value));
      if (std::abs(value) > bound)
        throw std::runtime_error(path + ": point " + std::to_string(p) + ": " + names[s] + " is " +
                                 describe(value) + ", not a plausible LiDAR point (expected |" +
                                 names[s] + "| <= " + describe(bound) +
                                 (s < 3 ? " m" : "") + ")");
    }
}

}  // namespace

PointCloud read_velodyne_bin(const std::string& path) {
  const std::string bytes = nn::read_file(path);
  if (bytes.size() % 16 != 0)
    throw std::runtime_error(path + ": velodyne .bin size " + std::to_string(bytes.size()) +
                             " bytes is not a multiple of 16 (float32 x, y, z, intensity)");
  PointCloud cloud;
  cloud.xyzi.resize(bytes.size() / 4);
  if (!bytes.empty()) std::memcpy(cloud.xyzi.data(), bytes.data(), bytes.size());
  check_points(path, cloud);
  return cloud;
}

void write_velodyne_bin(const std::string& path, const PointCloud& cloud) {
  if (cloud.xyzi.size() % 4 != 0)
    throw std::runtime_error(path + ": point cloud has " + std::to_string(cloud.xyzi.size()) +
                             " floats, expected a multiple of 4");
  nn::write_file_atomic(path, std::string_view(reinterpret_cast<const char*>(cloud.xyzi.data()),
                                               cloud.xyzi.size() * sizeof(float)));
}

PointCloud read_pcd(const std::string& path) {
  const std::string bytes = nn::read_file(path);
  size_t body = 0;
  const PcdHeader header = parse_pcd_header(path, bytes, body);

  // Which field feeds x, y, z, intensity (-1: absent).
  int slot_field[4] = {-1, -1, -1, -1};
  const char* slot_names[4] = {"x", "y", "z", "intensity"};
  for (size_t i = 0; i < header.fields.size(); ++i) {
    const std::string name = lowercase(header.fields[i].name);
    int slot = -1;
    if (name == "x") slot = 0;
    else if (name == "y") slot = 1;
    else if (name == "z") slot = 2;
    else if (name == "intensity" || name == "i") slot = 3;
    if (slot < 0) continue;
    const PcdField& f = header.fields[i];
    if (f.type != 'F' || (f.size != 4 && f.size != 8) || f.count != 1)
      pcd_error(path, "field '" + f.name + "': expected TYPE F, SIZE 4 or 8, COUNT 1, got TYPE " +
                          std::string(1, f.type) + " SIZE " + std::to_string(f.size) + " COUNT " +
                          std::to_string(f.count));
    slot_field[slot] = static_cast<int>(i);
  }
  for (int s = 0; s < 3; ++s)
    if (slot_field[s] < 0) pcd_error(path, std::string("header: missing field '") + slot_names[s] + "'");

  // The declared count must fit the bytes behind the header before anything is allocated.
  const size_t available = bytes.size() - std::min(body, bytes.size());
  if (header.data == "binary") {
    if (header.points > available / header.record_bytes)
      pcd_error(path, "header field 'POINTS': " + std::to_string(header.points) + " points of " +
                          std::to_string(header.record_bytes) + " bytes do not fit the " +
                          std::to_string(available) + " bytes of binary data after the header");
  } else if (header.data == "ascii") {
    // A point is record_tokens numbers, each at least one character and a separator.
    if (header.points > (available + 1) / 2 / header.record_tokens)
      pcd_error(path, "header field 'POINTS': " + std::to_string(header.points) + " points of " +
                          std::to_string(header.record_tokens) + " numbers cannot fit the " +
                          std::to_string(available) + " bytes of ascii data after the header");
  }

  PointCloud cloud;
  if (header.data == "binary" || header.data == "ascii") cloud.xyzi.assign(header.points * 4, 0.0f);
  if (header.data == "binary") {
    const char* data = bytes.data() + body;
    for (int s = 0; s < 4; ++s) {
      if (slot_field[s] < 0) continue;
      const PcdField& f = header.fields[slot_field[s]];
      for (size_t p = 0; p < header.points; ++p) {
        const char* src = data + p * header.record_bytes + f.offset;
        float value;
        if (f.size == 4) {
          std::memcpy(&value, src, 4);
        } else {
          double d;
          std::memcpy(&d, src, 8);
          value = static_cast<float>(d);
        }
        cloud.xyzi[4 * p + s] = value;
      }
    }
  } else if (header.data == "ascii") {
    const char* cursor = bytes.data() + body;
    const char* end = bytes.data() + bytes.size();
    std::vector<double> record(header.record_tokens);
    std::string token;
    for (size_t p = 0; p < header.points; ++p) {
      for (size_t t = 0; t < header.record_tokens; ++t) {
        while (cursor < end && std::isspace(static_cast<unsigned char>(*cursor))) ++cursor;
        const char* start = cursor;
        while (cursor < end && !std::isspace(static_cast<unsigned char>(*cursor))) ++cursor;
        if (start == cursor)
          pcd_error(path, "ascii data: expected " + std::to_string(header.points) +
                              " points, the data ends in point " + std::to_string(p));
        token.assign(start, cursor);
        char* stop = nullptr;
        record[t] = std::strtod(token.c_str(), &stop);
        if (stop == token.c_str() || *stop != '\0')
          pcd_error(path, "ascii data: point " + std::to_string(p) + ": '" + token +
                              "' is not a number");
      }
      for (int s = 0; s < 4; ++s)
        if (slot_field[s] >= 0)
          cloud.xyzi[4 * p + s] =
              static_cast<float>(record[header.fields[slot_field[s]].column]);
    }
  } else if (header.data == "binary_compressed") {
    pcd_error(path, "DATA binary_compressed is not supported; convert it with "
                    "`pcl_convert_pcd_ascii_binary <in> <out> 1` (binary) first");
  } else {
    pcd_error(path, "header field 'DATA': expected ascii or binary, got '" + header.data + "'");
  }
  cloud.has_intensity = slot_field[3] >= 0;
  check_points(path, cloud);
  return cloud;
}

std::string check_intensity(const std::string& path, const PointCloud& cloud) {
  if (!cloud.has_intensity)
    throw std::runtime_error(path + ": has no intensity field, but the model reads the LiDAR "
                             "intensity (data.inputs has \"intensity\"): use a scan with an "
                             "intensity field (PCD FIELDS x y z intensity, or a KITTI .bin)");
  bool all_zero = true;
  for (std::size_t p = 0; p < cloud.size(); ++p) {
    const float v = cloud.intensity(p);
    if (!(v >= 0.0f && v <= 1.0f)) {
      char value[32];
      std::snprintf(value, sizeof value, "%.9g", static_cast<double>(v));
      throw std::runtime_error(path + ": point " + std::to_string(p) + ": intensity " + value +
                               " is outside [0, 1], the range of KITTI's reflectance that the "
                               "model's \"intensity\" input expects (a sensor reporting 0..255 "
                               "needs its values divided by 255 first)");
    }
    all_zero = all_zero && v == 0.0f;
  }
  if (!all_zero || cloud.size() == 0) return {};
  const std::string why = path + ": every intensity of its " + std::to_string(cloud.size()) +
                          " points is 0, so the model's \"intensity\" input is blank for this scan";
  std::cerr << ("roadfuse: warning: " + why + "\n");
  return why;
}

PointCloud read_point_cloud(const std::string& path) {
  const std::string lower = lowercase(path);
  if (ends_with(lower, ".bin")) return read_velodyne_bin(path);
  if (ends_with(lower, ".pcd")) return read_pcd(path);
  throw std::runtime_error(path + ": unknown point cloud format: expected a .bin (KITTI velodyne) "
                                  "or .pcd file");
}

}  // namespace roadfuse::data
