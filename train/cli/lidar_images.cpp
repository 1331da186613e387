// `roadfuse lidar-images`: one frame's ALT/ADI/depth/intensity images as .npy and PNG previews.
#include <cstdio>
#include <memory>

#include "data/lidar_export.h"
#include "train/cli/cli.h"
#include "train/cli/options.h"
#include "train/core/outputs.h"

namespace {

// "WIDTHxHEIGHT" with positive sizes and nothing after them.
bool parse_grid(const std::string& text, int& width, int& height) {
  char tail = 0;
  return std::sscanf(text.c_str(), "%dx%d%c", &width, &height, &tail) == 2 && width > 0 && height > 0;
}

struct LidarImagesArgs {
  std::string kitti, frame, out, split = "training", grid;
  roadfuse::data::LidarImageOptions options;
  bool strict = false;
  bool force = false;
};

const roadfuse::cli::Registrar reg{"lidar-images", 20, roadfuse::cli::Mpi::one_process, [](CLI::App& app) {
  auto args = std::make_shared<LidarImagesArgs>();
  auto* cmd = app.add_subcommand(
      "lidar-images",
      "Project a frame's LiDAR scan into camera 2 and write its LiDAR images into OUT (created if\n"
      "missing): ID_alt.npy (velodyne z, m), ID_adi.npy (altitude difference, m/px, r = --adi-radius),\n"
      "ID_depth.npy (camera z, m), ID_intensity.npy, ID_sparse_alt.npy (NaN where no point landed),\n"
      "all float32 HxW in raw units, ID_valid.npy (uint8, 1 inside the points' convex hull),\n"
      "coloured PNG previews with a colour bar in raw units (the ADI on --adi-scale) and\n"
      "ID_overlay.png (the points on the image, coloured by depth).\n"
      "Needs image_2, calib and velodyne (.bin or .pcd) for the frame; no ground truth.\n"
      "Example: roadfuse lidar-images --kitti /data/kitti_road --frame um_000000 --out out/um0\n"
      "         python3 -c \"import numpy as np; print(np.load('out/um0/um_000000_alt.npy').shape)\"");
  cmd->add_option("--kitti", args->kitti, "KITTI road root holding training/ and testing/")->required();
  cmd->add_option("--frame", args->frame, "Frame id, e.g. um_000000")->required();
  cmd->add_option("--out", args->out, "Output folder")->required();
  cmd->add_option("--split", args->split, "training or testing")
      ->check(CLI::IsMember({"training", "testing"}))
      ->capture_default_str();
  cmd->add_option("--adi-radius", args->options.adi_radius, "ADI window radius r ((2r+1)^2 window)")
      ->check(roadfuse::cli::whole_number_in(1, 50, "an ADI window radius"))
      ->capture_default_str();
  cmd->add_option("--alt-clip-percentile", args->options.alt_clip_percentile,
                  "Raise ALT points below this percentile of their z (0 = off)")
      ->check(roadfuse::cli::number_in(0, 100, "a percentile"))
      ->capture_default_str();
  cmd->add_option("--grid", args->grid,
                  "Make the maps on a WxH grid, as data.lidar.resolution \"network\" does at "
                  "data.width x data.height (e.g. 416x128); default: the image's pixels")
      ->check([](const std::string& g) {
        int w = 0, h = 0;
        return parse_grid(g, w, h) ? std::string()
                                   : "expected WIDTHxHEIGHT with positive sizes, e.g. 416x128, got " + g;
      });
  args->options.adi_scale = "log";
  cmd->add_option("--adi-scale", args->options.adi_scale,
                  "The ADI preview's scale, as a model reads it (data.lidar.adi_scale; the demo "
                  "configs: log)")
      ->check(CLI::IsMember({"linear", "log"}))
      ->capture_default_str();
  cmd->add_flag("--strict", args->strict,
                "Refuse a frame without LiDAR coverage (0 points, or fewer than 3 in the image); "
                "default: write all-zero maps with a warning");
  roadfuse::cli::add_force_flag(cmd, args->force, "--out");
  cmd->callback([args] {
    roadfuse::train::check_output_folder(args->out, "--out", "lidar-images", {args->kitti}, args->force);
    if (!args->grid.empty()) {
      args->options.resolution = "network";
      parse_grid(args->grid, args->options.grid_width, args->options.grid_height);  // checked above
    }
    const auto result = roadfuse::data::export_lidar_images(args->kitti, args->split, args->frame,
                                                            args->out, args->options, args->strict);
    roadfuse::train::mark_output_folder(args->out, "--out", "lidar-images");
    std::printf("lidar-images: %s %dx%d: %zu points in the image, %zu after z-buffering\n",
                args->frame.c_str(), result.width, result.height, result.in_image_points,
                result.kept_points);
    for (const auto& f : result.files) std::printf("wrote %s\n", f.c_str());
  });
}};

}  // namespace
