// `roadfuse synth`: writes the synthetic KITTI-format road dataset (data/synth.h).
#include <chrono>
#include <cstdio>
#include <iostream>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "data/synth.h"
#include "nn/threads.h"
#include "train/cli/cli.h"
#include "train/cli/options.h"
#include "train/core/outputs.h"

namespace {

const roadfuse::cli::Registrar reg{"synth", 10, roadfuse::cli::Mpi::one_process, [](CLI::App& app) {
  auto opt = std::make_shared<roadfuse::data::SynthOptions>();
  auto out = std::make_shared<std::string>();
  auto without = std::make_shared<std::vector<std::string>>();
  auto* cmd = app.add_subcommand(
      "synth",
      "Generate a synthetic dataset in the KITTI road layout: ray-cast 3-D street scenes with\n"
      "camera images (through KITTI's P2), 64-beam LiDAR scans, calib files with KITTI's um_000000\n"
      "values and road ground truth in KITTI's colours, over um_/umm_/uu_ ids (um frames also get\n"
      "ego-lane ground truth, um_lane_*, as KITTI).\n"
      "Each sensor fails where it does on KITTI (LiDAR return loss, verges and bays at road height,\n"
      "shadows, road-coloured sidewalks, wet asphalt, ...; docs/SYNTH.md); --without switches\n"
      "such realism elements off. Deterministic per seed, whatever the thread count.\n"
      "Example: roadfuse synth --out datasets/synth --frames 289 --seed 0\n"
      "         roadfuse synth --out /tmp/easy --frames 50 --without lidar_return_loss,parking_bays");
  cmd->add_flag_callback(
      "--generator",
      [] {
        std::printf("%d\n", roadfuse::data::kSynthGenerator);
        throw CLI::Success();
      },
      "Print the scene generator's version and exit (raised whenever a seed's output changes)");
  // Required, but checked in the callback: --generator runs without it.
  cmd->add_option("--out", *out, "Output folder (gets training/{image_2,gt_image_2,calib,velodyne}); required");
  cmd->add_option("--frames", opt->frames, "Number of frames (default 289, as KITTI road training)")
      ->check(roadfuse::cli::whole_number_in(1, 1000000, "a frame count"));
  cmd->add_option("--seed", opt->seed, "Random seed (default 0)")
      ->check(roadfuse::cli::whole_number_in(0, std::numeric_limits<long long>::max(), "a seed"));
  cmd->add_option("--width", opt->width, "Image width (default 1242; the intrinsics are scaled)")
      ->check(roadfuse::cli::whole_number_in(16, 10000, "an image width in pixels"));
  cmd->add_option("--height", opt->height, "Image height (default 375)")
      ->check(roadfuse::cli::whole_number_in(16, 10000, "an image height in pixels"));
  cmd->add_option("--lidar-fov", opt->lidar_azimuth_fov_deg,
                  "LiDAR azimuth field in degrees around the camera axis (default 100; 360 = full sweep)")
      ->check(roadfuse::cli::number_in(1, 360, "an azimuth field in degrees"));
  std::string element_help = "Realism elements to switch off, comma-separated (\"all\": every one):";
  for (const auto& e : roadfuse::data::synth_elements())
    element_help += std::string("\n  ") + e.name + ": " + e.description;
  cmd->add_option("--without", *without, element_help)->delimiter(',');
  auto force = std::make_shared<bool>(false);
  roadfuse::cli::add_force_flag(cmd, *force, "--out");
  cmd->callback([opt, out, without, force] {
    if (out->empty()) throw CLI::RequiredError("--out");
    // A folder holding another dataset would have its frames replaced.
    roadfuse::train::claim_output_folder(*out, "--out", "synth", {}, *force);
    roadfuse::data::disable_synth_elements(opt->realism, *without);
    const auto start = std::chrono::steady_clock::now();
    roadfuse::data::write_synthetic_dataset(*out, *opt);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::printf("synth: wrote %d frames (%dx%d, seed %llu) to %s/training in %.1f s on %d threads\n",
                opt->frames, opt->width, opt->height, static_cast<unsigned long long>(opt->seed),
                out->c_str(), seconds, roadfuse::nn::num_threads());
  });
}};

}  // namespace
