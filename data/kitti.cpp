#include "data/kitti.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <array>
#include <climits>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>
#include <stdexcept>

#include "nn/atomic_file.h"

namespace roadfuse::data {

namespace fs = std::filesystem;

namespace {

const std::regex& road_id_pattern() {
  static const std::regex pattern("^(um|umm|uu)_([0-9]{6})$");
  return pattern;
}

std::string missing_dataset_message(const std::string& root, const std::string& split) {
  return root + ": no KITTI road dataset here (missing '" + split +
         "/'). The KITTI road benchmark (https://www.cvlibs.net/datasets/kitti/eval_road.php) "
         "needs a free registration: download data_road.zip and data_road_velodyne.zip, unzip "
         "both into one folder (it then holds training/ and testing/) and pass that folder. "
         "Or run `roadfuse synth --out DIR` to write a synthetic dataset in the same layout.";
}

// Decodes an image with imread `flags`; imread returns an empty Mat for missing and corrupt
// files alike, so both are told apart here and named.
cv::Mat decode_or_throw(const std::string& path, const char* what, int flags) {
  if (!fs::exists(path)) throw std::runtime_error(path + ": " + what + " not found");
  if (fs::is_directory(path)) throw std::runtime_error(path + ": " + what + ": is a directory, expected a file");
  cv::Mat image;
  try {
    image = cv::imread(path, flags);
  } catch (const cv::Exception& e) {
    throw std::runtime_error(path + ": cannot decode " + what + ": " + e.what());
  }
  if (image.empty())
    throw std::runtime_error(path + ": cannot decode " + what + " (unreadable or corrupt image)");
  return image;
}

// Reads a colour image as 8-bit BGR. Decoded unchanged first: IMREAD_COLOR would turn a
// greyscale file into three equal channels and pass it as colour. Alpha is dropped and 16-bit
// samples keep their high byte, as IMREAD_COLOR does.
cv::Mat read_color_or_throw(const std::string& path, const char* what) {
  // A PNG's size is in its IHDR chunk (bytes 16..23, big-endian): checked before decoding.
  if (std::ifstream in{path, std::ios::binary}) {
    unsigned char head[24] = {};
    if (in.read(reinterpret_cast<char*>(head), sizeof head) && head[0] == 0x89 && head[1] == 'P' &&
        head[2] == 'N' && head[3] == 'G' && head[12] == 'I' && head[13] == 'H' && head[14] == 'D' && head[15] == 'R') {
      auto be32 = [&](int at) {
        return int64_t(head[at]) << 24 | int64_t(head[at + 1]) << 16 | int64_t(head[at + 2]) << 8 | int64_t(head[at + 3]);
      };
      // The decoded image, its LiDAR maps and their interpolation: about 40 bytes a pixel.
      check_image_size(be32(16), be32(20), path + ": " + what, 40);
    }
  }
  cv::Mat image = decode_or_throw(path, what, cv::IMREAD_UNCHANGED);
  if (image.channels() != 3 && image.channels() != 4)
    throw std::runtime_error(path + ": " + what + ": expected a colour image (3 channels, or 4 with "
                             "alpha), got " + std::to_string(image.channels()) + " channel(s)" +
                             (image.channels() <= 2 ? " (greyscale)" : ""));
  if (image.depth() != CV_8U) {
    if (image.depth() != CV_16U)
      throw std::runtime_error(path + ": " + what + ": expected 8- or 16-bit samples, got OpenCV depth " +
                               std::to_string(image.depth()));
    cv::Mat eight;
    image.convertTo(eight, CV_8U, 1.0 / 256.0);
    image = eight;
  }
  if (image.channels() == 4) {
    cv::Mat bgr;
    cv::cvtColor(image, bgr, cv::COLOR_BGRA2BGR);
    image = bgr;
  }
  return image;
}

// KITTI's gt_image_2 files are PNG. imdecode would try every codec OpenCV has on anything else
// (DICOM, TIFF, ...), so a JPEG or a truncated download named .png is refused by its first bytes.
void require_png_signature(const std::string& path, const char* what, const std::string& bytes) {
  static constexpr std::array<unsigned char, 8> kPng = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  const std::size_t got = std::min(bytes.size(), kPng.size());
  if (got == kPng.size() && std::equal(kPng.begin(), kPng.end(), bytes.begin(),
                                       [](unsigned char a, char b) { return a == static_cast<unsigned char>(b); }))
    return;
  std::string hex;
  for (std::size_t i = 0; i < got; ++i) {
    char byte[4];
    std::snprintf(byte, sizeof byte, "%s%02x", i ? " " : "", static_cast<unsigned char>(bytes[i]));
    hex += byte;
  }
  throw std::runtime_error(path + ": " + what + ": not a PNG file (" +
                           (got == 0 ? std::string("empty") : "starts with bytes " + hex) +
                           "; KITTI's gt_image_2 is PNG, whose first bytes are 89 50 4e 47 0d 0a 1a 0a)");
}

}  // namespace

std::string frame_category(const std::string& id) {
  std::smatch match;
  if (std::regex_match(id, match, road_id_pattern())) return match[1].str();
  return "";
}

KittiLayout::KittiLayout(std::string root_dir, std::string split_name, std::string target_name)
    : root(std::move(root_dir)), split(std::move(split_name)), target(std::move(target_name)) {
  check_target(target, "KITTI target");
  if (split != "training" && split != "testing")
    throw std::runtime_error("KITTI split '" + split + "': expected 'training' or 'testing'");
  if (!fs::is_directory(split_dir())) throw std::runtime_error(missing_dataset_message(root, split));
}

std::string KittiLayout::split_dir() const { return (fs::path(root) / split).string(); }

std::string KittiLayout::image_path(const std::string& id) const {
  return (fs::path(split_dir()) / "image_2" / (id + ".png")).string();
}

std::string road_result_name(const std::string& id) {
  std::smatch match;
  if (std::regex_match(id, match, road_id_pattern())) return match[1].str() + "_road_" + match[2].str();
  return id + "_road";  // not a road id: no KITTI convention, keep something predictable
}

std::string lane_result_name(const std::string& id) {
  std::smatch match;
  if (std::regex_match(id, match, road_id_pattern())) return match[1].str() + "_lane_" + match[2].str();
  return id + "_lane";
}

std::string result_name(const std::string& id, const std::string& target) {
  check_target(target);
  return target == "lane" ? lane_result_name(id) : road_result_name(id);
}

void check_target(const std::string& target, const std::string& what) {
  if (target != "road" && target != "lane")
    throw std::runtime_error(what + ": unknown target '" + target +
                             "': expected road (every frame's road) or lane (the ego-lane of the um frames)");
}

std::string KittiLayout::gt_path(const std::string& id) const {
  return (fs::path(split_dir()) / "gt_image_2" / (result_name(id, target) + ".png")).string();
}

std::string KittiLayout::calib_path(const std::string& id) const {
  return (fs::path(split_dir()) / "calib" / (id + ".txt")).string();
}

std::string KittiLayout::velodyne_path(const std::string& id) const {
  const fs::path dir = fs::path(split_dir()) / "velodyne";
  const fs::path bin = dir / (id + ".bin");
  const fs::path pcd = dir / (id + ".pcd");
  if (!fs::exists(bin) && fs::exists(pcd)) return pcd.string();
  return bin.string();
}

bool KittiLayout::has_gt(const std::string& id) const { return fs::exists(gt_path(id)); }

std::vector<std::string> KittiLayout::frame_ids() const {
  const fs::path dir = fs::path(split_dir()) / "image_2";
  if (!fs::is_directory(dir))
    throw std::runtime_error(dir.string() + ": missing image_2/ folder of the KITTI road layout");
  std::vector<std::string> ids;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (!entry.is_regular_file() || entry.path().extension() != ".png") continue;
    const std::string id = entry.path().stem().string();
    const std::string category = frame_category(id);
    if (category.empty() || (target == "lane" && category != "um")) continue;
    ids.push_back(id);
  }
  std::sort(ids.begin(), ids.end());
  if (target == "lane" && ids.empty())
    throw std::runtime_error(dir.string() + ": no um frame (um_NNNNNN.png): the ego-lane task "
                             "(target lane) has ground truth for the um frames only");

  // A frame whose gt, calib or velodyne file exists but whose image does not is incomplete:
  // an error naming the missing image (and the file that lists it), not a dropped frame.
  static const std::regex road_gt_name("^(um|umm|uu)_road_([0-9]{6})\\.png$");
  static const std::regex lane_gt_name("^(um)_lane_([0-9]{6})\\.png$");
  const std::regex& gt_name = target == "lane" ? lane_gt_name : road_gt_name;
  std::vector<std::pair<std::string, std::string>> others;  // (id, file)
  auto scan = [&](const char* sub, const char* extension) {
    const fs::path folder = fs::path(split_dir()) / sub;
    if (!fs::is_directory(folder)) return;
    for (const auto& entry : fs::directory_iterator(folder)) {
      if (!entry.is_regular_file() || entry.path().extension() != extension) continue;
      const std::string id = entry.path().stem().string();
      const std::string category = frame_category(id);
      if (!category.empty() && (target != "lane" || category == "um")) others.emplace_back(id, entry.path().string());
    }
  };
  scan("calib", ".txt");
  scan("velodyne", ".bin");
  scan("velodyne", ".pcd");
  const fs::path gt_dir = fs::path(split_dir()) / "gt_image_2";
  if (fs::is_directory(gt_dir))
    for (const auto& entry : fs::directory_iterator(gt_dir)) {
      std::smatch match;
      const std::string name = entry.path().filename().string();
      if (entry.is_regular_file() && std::regex_match(name, match, gt_name))
        others.emplace_back(match[1].str() + "_" + match[2].str(), entry.path().string());
    }
  std::sort(others.begin(), others.end());
  for (const auto& [id, file] : others)
    if (!std::binary_search(ids.begin(), ids.end(), id))
      throw std::runtime_error(image_path(id) + ": image of frame " + id +
                               " not found (incomplete frame: " + file +
                               " exists; expected image_2/" + id + ".png beside it)");
  return ids;
}

std::vector<std::string> list_frames(const std::string& root, const std::string& split,
                                     const std::string& target) {
  return KittiLayout(root, split, target).frame_ids();
}

void read_road_gt(const std::string& path, cv::Mat& road, cv::Mat& valid, const char* what) {
  if (!fs::exists(path)) throw std::runtime_error(path + ": " + what + " not found");
  // The file is read once: the signature check and the decoder see the same bytes.
  const std::string bytes = nn::read_file(path);
  require_png_signature(path, what, bytes);
  if (bytes.size() > static_cast<std::size_t>(INT_MAX))
    throw std::runtime_error(path + ": " + what + ": " + std::to_string(bytes.size()) +
                             " bytes, too large for a " + what + " PNG");
  // Unchanged, not IMREAD_COLOR: a grey GT would otherwise become white, i.e. all road.
  cv::Mat bgr;
  try {
    bgr = cv::imdecode(cv::Mat(1, static_cast<int>(bytes.size()), CV_8U, const_cast<char*>(bytes.data())),
                       cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw std::runtime_error(path + ": cannot decode " + std::string(what) + ": " + e.what());
  }
  if (bgr.empty())
    throw std::runtime_error(path + ": cannot decode " + std::string(what) + " (unreadable or corrupt image)");
  if (bgr.type() != CV_8UC3)
    throw std::runtime_error(path + ": " + what + ": expected an 8-bit 3-channel colour PNG "
                             "(KITTI road magenta, not-road red, don't-care black), got " +
                             std::to_string(bgr.channels()) + " channel(s) of " +
                             (bgr.depth() == CV_8U ? "8" : bgr.depth() == CV_16U ? "16" : "?") +
                             "-bit");
  road.create(bgr.size(), CV_8U);
  valid.create(bgr.size(), CV_8U);
  for (int y = 0; y < bgr.rows; ++y) {
    const cv::Vec3b* src = bgr.ptr<cv::Vec3b>(y);
    uint8_t* r = road.ptr<uint8_t>(y);
    uint8_t* v = valid.ptr<uint8_t>(y);
    for (int x = 0; x < bgr.cols; ++x) {
      const cv::Vec3b c = src[x];
      const bool known = c[1] == 0 && (c[0] == 0 || c[0] == 255) && (c[2] == 0 || c[2] == 255) &&
                         !(c[0] == 255 && c[2] == 0);
      if (!known)
        throw std::runtime_error(
            path + ": " + what + ": pixel (x " + std::to_string(x) + ", y " + std::to_string(y) +
            ") has colour RGB (" + std::to_string(c[2]) + ", " + std::to_string(c[1]) + ", " +
            std::to_string(c[0]) + "), expected road (255, 0, 255), not road (255, 0, 0) or "
            "don't care (0, 0, 0)");
      r[x] = c[0] > 0 ? 1 : 0;  // blue: road (magenta 255,0,255)
      v[x] = c[2] > 0 ? 1 : 0;  // red: valid (black is "don't care")
    }
  }
}

cv::Mat read_image(const std::string& path) { return read_color_or_throw(path, "image"); }

void check_image_size(int64_t width, int64_t height, const std::string& what, double bytes_per_pixel) {
  if (width >= 1 && height >= 1 && width <= kMaxImagePixels && height <= kMaxImagePixels &&
      width * height <= kMaxImagePixels)
    return;
  const double pixels = double(width) * double(height);
  char text[256];
  std::snprintf(text, sizeof text,
                ": %lld x %lld is %.0f pixels, which would need about %.1f GB (%.0f bytes per pixel); "
                "at most %lld pixels (8192 x 8192) are made, KITTI's images are 1242 x 375",
                static_cast<long long>(width), static_cast<long long>(height), pixels,
                pixels * bytes_per_pixel / 1e9, bytes_per_pixel, static_cast<long long>(kMaxImagePixels));
  throw std::runtime_error(what + text);
}

}  // namespace roadfuse::data
