#pragma once
// The KITTI road benchmark layout:
//   ROOT/training/{image_2,gt_image_2,calib,velodyne}/   ROOT/testing/{image_2,calib,velodyne}/
// Frame ids are um_NNNNNN, umm_NNNNNN and uu_NNNNNN; the category ("um", "umm", "uu") is kept.
// Ground truth: gt_image_2/<cat>_road_<NNNNNN>.png; the ego-lane task's (UM frames only):
// gt_image_2/um_lane_<NNNNNN>.png, coded as the road GT (lane magenta, not lane red).
#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace roadfuse::data {

// "um_000000" -> "um"; "" for an id that is not a road-benchmark id (e.g. object "000000").
std::string frame_category(const std::string& id);

// The devkit's name of a frame's road result, without ".png": "um_000012" -> "um_road_000012"
// (gt_image_2 and the server's submission use it); "<id>_road" for other ids.
std::string road_result_name(const std::string& id);

// The devkit's name of a frame's ego-lane result: "um_000012" -> "um_lane_000012" (UM frames
// only; "<id>_lane" for other ids).
std::string lane_result_name(const std::string& id);
// road_result_name or lane_result_name by data.target ("road" or "lane").
std::string result_name(const std::string& id, const std::string& target);
// Throws "<what>: unknown target '<t>': expected road ... or lane ..." for any other target.
void check_target(const std::string& target, const std::string& what = "data.target");
// The category the lane task's frames are scored under: the KITTI server's UM_LANE.
inline constexpr const char* kLaneCategory = "um_lane";

struct KittiLayout {
  std::string root;   // dataset folder holding training/ and testing/
  std::string split;  // "training" or "testing"
  // "road" (every frame, gt <cat>_road_*) or "lane" (the um frames only, gt um_lane_*).
  std::string target = "road";

  // Throws if split is neither, or if ROOT/<split> does not exist; the message says where
  // KITTI road comes from and that `roadfuse synth` makes a synthetic dataset in this layout.
  KittiLayout(std::string root, std::string split = "training", std::string target = "road");

  std::string split_dir() const;                       // ROOT/<split>
  std::string image_path(const std::string& id) const;  // image_2/<id>.png
  std::string gt_path(const std::string& id) const;     // gt_image_2/<result_name>.png (target's)
  std::string calib_path(const std::string& id) const;  // calib/<id>.txt
  // velodyne/<id>.bin, or velodyne/<id>.pcd when there is no .bin (the .bin path if neither).
  std::string velodyne_path(const std::string& id) const;
  bool has_gt(const std::string& id) const;

  // Ids of image_2/*.png that are road ids, sorted by name. Throws if image_2/ is missing, and
  // for an incomplete frame: a road id with a gt_image_2, calib or velodyne file but no
  // image_2/<id>.png (the error names the missing image and the file that exists).
  // Target "lane": the um ids only; no um frame is an error naming image_2/.
  std::vector<std::string> frame_ids() const;
};

// Same as KittiLayout(root, split, target).frame_ids().
std::vector<std::string> list_frames(const std::string& root, const std::string& split,
                                     const std::string& target = "road");

// KITTI road GT PNG: road = blue > 0, valid = red > 0; both CV_8U with 0/1. The file must be
// an 8-bit 3-channel colour PNG whose every pixel is exactly one of the devkit's classes
// (RGB): road (255, 0, 255), not road (255, 0, 0), don't care (0, 0, 0). Anything else is an
// error naming the file: unreadable or corrupt files, grey/RGBA/16-bit files (a grey GT would
// read as all road), and a pixel of another colour, named by (x, y) and its colour (a road
// painted green would otherwise silently become don't care). The ego-lane GT (um_lane_*) has
// the same coding; `what` names the kind of file in errors.
void read_road_gt(const std::string& path, cv::Mat& road, cv::Mat& valid,
                  const char* what = "road ground truth");
// A colour image as CV_8UC3 BGR; unreadable or corrupt files are errors naming the file.
cv::Mat read_image(const std::string& path);

// The largest image or map roadfuse makes: 2^26 pixels (8192 x 8192; KITTI's images are
// 1242 x 375). Checked before anything is allocated, so a 20000 x 20000 file or a
// --grid 100000x100000 is an error naming it, not a bare std::bad_alloc.
inline constexpr int64_t kMaxImagePixels = int64_t(1) << 26;
// Throws "<what>: W x H is N pixels, which would need about X GB (B bytes per pixel); at most
// 67108864 pixels (8192 x 8192) are read" when width x height > kMaxImagePixels (or a side < 1).
void check_image_size(int64_t width, int64_t height, const std::string& what, double bytes_per_pixel);

}  // namespace roadfuse::data
