#include "data/calib.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "nn/atomic_file.h"

namespace roadfuse::data {

namespace {

Eigen::Matrix4d pad_to_4x4(const Eigen::Matrix3d& r) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = r;
  return m;
}

Eigen::Matrix4d pad_to_4x4(const Matrix34d& t) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topRows<3>() = t;
  return m;
}

using KeyValues = std::map<std::string, std::vector<double>>;

KeyValues parse_key_values(const std::string& path) {
  std::string text = nn::read_file(path);
  // A UTF-8 byte order mark (an editor's) is no part of the first key.
  if (text.compare(0, 3, "\xEF\xBB\xBF") == 0) text.erase(0, 3);
  std::istringstream in(text);
  KeyValues result;
  std::string line;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.find_first_not_of(" \t") == std::string::npos) continue;
    const size_t colon = line.find(':');
    if (colon == std::string::npos)
      throw std::runtime_error(path + ": line " + std::to_string(line_number) +
                               ": expected 'key: values'");
    std::string key = line.substr(0, colon);
    key.erase(0, key.find_first_not_of(" \t"));
    key.erase(key.find_last_not_of(" \t") + 1);
    std::istringstream values(line.substr(colon + 1));
    std::vector<double> numbers;
    std::string token;
    while (values >> token) {
      errno = 0;
      char* end = nullptr;
      const double value = std::strtod(token.c_str(), &end);
      if (end == token.c_str() || *end != '\0' || errno == ERANGE)
        throw std::runtime_error(path + ": key '" + key + "': value " +
                                 std::to_string(numbers.size() + 1) + " '" + token +
                                 "' is not a number");
      if (!std::isfinite(value))
        throw std::runtime_error(path + ": key '" + key + "': value " +
                                 std::to_string(numbers.size() + 1) + " '" + token +
                                 "' is not finite (expected a finite number)");
      numbers.push_back(value);
    }
    if (!result.emplace(key, std::move(numbers)).second)
      throw std::runtime_error(path + ": line " + std::to_string(line_number) + ": key '" + key +
                               "' appears twice (expected each key once)");
  }
  return result;
}

const std::vector<double>& require_key(const KeyValues& kv, const std::string& path,
                                       const std::string& key, size_t count) {
  const auto it = kv.find(key);
  if (it == kv.end()) throw std::runtime_error(path + ": missing key '" + key + "'");
  if (it->second.size() != count)
    throw std::runtime_error(path + ": key '" + key + "': expected " + std::to_string(count) +
                             " values, got " + std::to_string(it->second.size()));
  return it->second;
}

Matrix34d to_3x4(const std::vector<double>& v) {
  Matrix34d m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = v[r * 4 + c];
  return m;
}

Eigen::Matrix3d to_3x3(const std::vector<double>& v) {
  Eigen::Matrix3d m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m(r, c) = v[r * 3 + c];
  return m;
}

template <typename Matrix>
std::string format_line(const std::string& key, const Matrix& m) {
  std::string line = key + ":";
  char buffer[32];
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) {
      std::snprintf(buffer, sizeof buffer, " %.12e", m(r, c));
      line += buffer;
    }
  return line + "\n";
}

}  // namespace

Matrix34d Calib::velo_to_image() const { return P2 * velo_to_rect_cam(); }

Eigen::Matrix4d Calib::velo_to_rect_cam() const {
  return pad_to_4x4(R0_rect) * pad_to_4x4(Tr_velo_to_cam);
}

Calib read_calib(const std::string& path) {
  const KeyValues kv = parse_key_values(path);
  Calib calib;
  calib.P0 = to_3x4(require_key(kv, path, "P0", 12));
  calib.P1 = to_3x4(require_key(kv, path, "P1", 12));
  calib.P2 = to_3x4(require_key(kv, path, "P2", 12));
  // The two matrices every LiDAR map goes through: all zero projects every point to one pixel
  // (or none), which would surface later as a scan without coverage.
  if (calib.P2.isZero(0.0))
    throw std::runtime_error(path + ": key 'P2': all 12 values are 0 (expected camera 2's projection matrix)");
  calib.P3 = to_3x4(require_key(kv, path, "P3", 12));
  calib.R0_rect = to_3x3(require_key(kv, path, "R0_rect", 9));
  if (calib.R0_rect.isZero(0.0))
    throw std::runtime_error(path + ": key 'R0_rect': all 9 values are 0 (expected the rectifying rotation)");
  calib.Tr_velo_to_cam = to_3x4(require_key(kv, path, "Tr_velo_to_cam", 12));
  calib.Tr_imu_to_velo = to_3x4(require_key(kv, path, "Tr_imu_to_velo", 12));
  if (kv.count("Tr_cam_to_road"))
    calib.Tr_cam_to_road = to_3x4(require_key(kv, path, "Tr_cam_to_road", 12));
  return calib;
}

void write_calib(const std::string& path, const Calib& calib) {
  std::string text;
  text += format_line("P0", calib.P0);
  text += format_line("P1", calib.P1);
  text += format_line("P2", calib.P2);
  text += format_line("P3", calib.P3);
  text += format_line("R0_rect", calib.R0_rect);
  text += format_line("Tr_velo_to_cam", calib.Tr_velo_to_cam);
  text += format_line("Tr_imu_to_velo", calib.Tr_imu_to_velo);
  if (calib.Tr_cam_to_road) text += format_line("Tr_cam_to_road", *calib.Tr_cam_to_road);
  nn::write_file_atomic(path, text);
}

}  // namespace roadfuse::data
