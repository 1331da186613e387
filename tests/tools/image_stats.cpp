// image_stats FILE: prints "WIDTH HEIGHT COLOURS DOMINANT" for a picture: its size, how many
// distinct colours it has and the share of pixels in its most common colour. What
// tests/cli/report_html.sh uses to tell a rendered page from a blank screenshot.
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cstdint>
#include <cstdio>
#include <unordered_map>

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: image_stats FILE\n");
    return 2;
  }
  const cv::Mat image = cv::imread(argv[1], cv::IMREAD_COLOR);
  if (image.empty()) {
    std::fprintf(stderr, "image_stats: %s: not a picture OpenCV can read\n", argv[1]);
    return 1;
  }
  std::unordered_map<uint32_t, int64_t> counts;
  for (int r = 0; r < image.rows; ++r) {
    const cv::Vec3b* row = image.ptr<cv::Vec3b>(r);
    for (int c = 0; c < image.cols; ++c)
      ++counts[(uint32_t{row[c][0]} << 16) | (uint32_t{row[c][1]} << 8) | row[c][2]];
  }
  int64_t dominant = 0;
  for (const auto& entry : counts) dominant = std::max(dominant, entry.second);
  std::printf("%d %d %zu %.4f\n", image.cols, image.rows, counts.size(),
              static_cast<double>(dominant) / (static_cast<double>(image.rows) * image.cols));
  return 0;
}
