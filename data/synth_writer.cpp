// Writing synthetic frames in the KITTI road layout (see data/synth.h).
#include <omp.h>

#include <filesystem>
#include <set>
#include <opencv2/imgcodecs.hpp>
#include <stdexcept>
#include <string>
#include <vector>

#include "data/synth.h"
#include "nn/atomic_file.h"
#include "nn/threads.h"

namespace roadfuse::data {

namespace {

std::string encode_png(const cv::Mat& image, const std::string& path) {
  std::vector<uint8_t> bytes;
  if (!cv::imencode(".png", image, bytes)) throw std::runtime_error(path + ": PNG encoding failed");
  return std::string(bytes.begin(), bytes.end());
}

void write_frame(const std::string& root, const SynthFrame& fr) {
  const std::string num = fr.id.substr(fr.id.find('_') + 1);
  const std::string image_path = root + "/image_2/" + fr.id + ".png";
  const std::string gt_path = root + "/gt_image_2/" + fr.category + "_road_" + num + ".png";
  const std::string calib_path = root + "/calib/" + fr.id + ".txt";
  const std::string bin_path = root + "/velodyne/" + fr.id + ".bin";
  nn::write_file_atomic(image_path, encode_png(fr.rgb, image_path));
  nn::write_file_atomic(gt_path, encode_png(fr.gt, gt_path));
  if (!fr.lane_gt.empty()) {
    const std::string lane_path = root + "/gt_image_2/" + fr.category + "_lane_" + num + ".png";
    nn::write_file_atomic(lane_path, encode_png(fr.lane_gt, lane_path));
  }
  write_calib(calib_path, fr.calib);
  write_velodyne_bin(bin_path, fr.cloud);
}

}  // namespace

void write_synthetic_dataset(const std::string& out_dir, const SynthOptions& options) {
  if (options.frames < 1)
    throw std::runtime_error("synth: --frames: expected at least 1, got " + std::to_string(options.frames));
  const std::string root = out_dir + "/training";
  for (const char* sub : {"image_2", "gt_image_2", "calib", "velodyne"}) {
    std::error_code ec;
    std::filesystem::create_directories(root + "/" + sub, ec);
    if (ec) throw std::runtime_error(root + "/" + sub + ": cannot create directory: " + ec.message());
  }
  // A folder from an earlier, larger run would leave stray frames that the loader picks up.
  std::set<std::string> ours;
  for (const std::string& id : synthetic_frame_ids(options.frames)) {
    const std::string cat = id.substr(0, id.find('_')), num = id.substr(id.find('_') + 1);
    ours.insert("image_2/" + id + ".png");
    ours.insert("gt_image_2/" + cat + "_road_" + num + ".png");
    if (cat == "um") ours.insert("gt_image_2/um_lane_" + num + ".png");
    ours.insert("calib/" + id + ".txt");
    ours.insert("velodyne/" + id + ".bin");
  }
  for (const char* sub : {"image_2", "gt_image_2", "calib", "velodyne"})
    for (const auto& entry : std::filesystem::directory_iterator(root + "/" + sub)) {
      const std::string name = std::string(sub) + "/" + entry.path().filename().string();
      if (!ours.count(name))
        throw std::runtime_error(root + "/" + name + ": not part of a " + std::to_string(options.frames) +
                                 "-frame synthetic dataset; write into an empty folder (--out)");
    }
  std::vector<std::string> errors(options.frames);
  const int threads = nn::num_threads();
  // Each frame depends only on (seed, index), so the schedule cannot change the bytes.
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
  for (int i = 0; i < options.frames; ++i) {
    try {
      write_frame(root, render_synthetic_frame(options, i));
    } catch (const std::exception& e) {
      errors[i] = e.what();
    }
  }
  for (const std::string& e : errors)
    if (!e.empty()) throw std::runtime_error(e);
}

}  // namespace roadfuse::data
