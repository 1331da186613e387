#include "data/npy.h"

#include <cstdint>
#include <cstring>
#include <regex>
#include <stdexcept>

#include "nn/atomic_file.h"

namespace roadfuse::data {

namespace {
constexpr char kMagic[] = "\x93NUMPY";
constexpr size_t kMagicSize = 6;

// The magic, version 1.0 and the header dict padded so the data starts on a 64-byte boundary
// (NumPy's rule).
std::string npy_header(const std::string& descr, const std::vector<int64_t>& shape) {
  std::string dims;  // Python's tuple: (2, 3), (3,) for one dimension
  for (std::size_t i = 0; i < shape.size(); ++i) dims += (i ? ", " : "") + std::to_string(shape[i]);
  if (shape.size() == 1) dims += ",";
  std::string dict =
      "{'descr': '" + descr + "', 'fortran_order': False, 'shape': (" + dims + "), }";
  const size_t preamble = kMagicSize + 2 + 2;
  const size_t total = (preamble + dict.size() + 1 + 63) / 64 * 64;
  dict.append(total - preamble - dict.size() - 1, ' ');
  dict.push_back('\n');
  std::string bytes(kMagic, kMagicSize);
  bytes.push_back('\x01');
  bytes.push_back('\x00');
  const uint16_t header_len = static_cast<uint16_t>(dict.size());
  bytes.push_back(static_cast<char>(header_len & 0xff));
  bytes.push_back(static_cast<char>(header_len >> 8));
  return bytes + dict;
}

}  // namespace

void write_npy(const std::string& path, const cv::Mat& mat) {
  std::string descr;
  if (mat.type() == CV_32F) descr = "<f4";
  else if (mat.type() == CV_8U) descr = "|u1";
  else
    throw std::runtime_error(path + ": write_npy: expected a 2-D CV_32F or CV_8U matrix, got "
                                    "OpenCV type " + std::to_string(mat.type()));
  if (mat.dims != 2) throw std::runtime_error(path + ": write_npy: expected a 2-D matrix");
  std::string bytes = npy_header(descr, {mat.rows, mat.cols});
  const size_t row_bytes = mat.cols * mat.elemSize();
  const size_t start = bytes.size();
  bytes.resize(start + row_bytes * mat.rows);
  for (int y = 0; y < mat.rows; ++y)
    std::memcpy(bytes.data() + start + y * row_bytes, mat.ptr(y), row_bytes);
  nn::write_file_atomic(path, bytes);
}

void write_npy(const std::string& path, const std::vector<int64_t>& shape, const float* values) {
  int64_t count = 1;
  for (int64_t d : shape) {
    if (d < 0) throw std::runtime_error(path + ": write_npy: negative dimension " + std::to_string(d));
    count *= d;
  }
  std::string bytes = npy_header("<f4", shape);
  const size_t start = bytes.size();
  bytes.resize(start + static_cast<size_t>(count) * sizeof(float));
  if (count > 0) std::memcpy(bytes.data() + start, values, static_cast<size_t>(count) * sizeof(float));
  nn::write_file_atomic(path, bytes);
}

cv::Mat read_npy(const std::string& path) {
  const std::string bytes = nn::read_file(path);
  if (bytes.size() < 10 || bytes.compare(0, kMagicSize, kMagic, kMagicSize) != 0)
    throw std::runtime_error(path + ": not a NumPy .npy file (bad magic)");
  if (bytes[6] != 1)
    throw std::runtime_error(path + ": .npy version " + std::to_string(int(bytes[6])) +
                             ": expected 1");
  const size_t header_len = static_cast<uint8_t>(bytes[8]) | (static_cast<uint8_t>(bytes[9]) << 8);
  if (bytes.size() < 10 + header_len) throw std::runtime_error(path + ": truncated .npy header");
  const std::string dict = bytes.substr(10, header_len);
  static const std::regex pattern(
      R"(\{'descr': '([<|]\w\d)', 'fortran_order': (True|False), 'shape': \((\d+), (\d+)\), \})");
  std::smatch m;
  if (!std::regex_search(dict, m, pattern))
    throw std::runtime_error(path + ": .npy header: expected a 2-D '<f4' or '|u1' array, got " + dict);
  if (m[2] == "True") throw std::runtime_error(path + ": .npy header: fortran_order True is not supported");
  int type;
  if (m[1] == "<f4") type = CV_32F;
  else if (m[1] == "|u1") type = CV_8U;
  else throw std::runtime_error(path + ": .npy descr '" + m[1].str() + "': expected '<f4' or '|u1'");
  const int rows = std::stoi(m[3]);
  const int cols = std::stoi(m[4]);
  cv::Mat mat(rows, cols, type);
  const size_t need = mat.total() * mat.elemSize();
  if (bytes.size() - 10 - header_len != need)
    throw std::runtime_error(path + ": .npy data: expected " + std::to_string(need) +
                             " bytes, got " + std::to_string(bytes.size() - 10 - header_len));
  std::memcpy(mat.data, bytes.data() + 10 + header_len, need);
  return mat;
}

}  // namespace roadfuse::data
