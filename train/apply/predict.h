#pragma once
// Applying trained models to the frames of a KITTI layout folder (`roadfuse predict`): per frame
// an 8-bit road probability PNG named as the devkit and the server expect
// (<out>/um_road_000000.png; a data.target "lane" model: the um frames only, <out>/um_lane_000000.png,
// as the server's UM_LANE category), an overlay (<out>/overlay/<id>.png, road >= 0.5 in green), with bev
// the server's bird's-eye-view image (<out>/bev/), and with save_arrays the network's input and
// output as .npy. Several models are merged per frame (eval/ensemble.h), in BEV after the
// transform.
//
// Frames run one at a time with the network on every thread, or (parallel_frames, with several
// threads) that many frames at once, each on one core with its own copy of the models: no stage
// then waits on another, and every frame's bytes are those of one thread.
#include <string>
#include <vector>

#include "eval/ensemble.h"
#include "train/apply/models.h"

namespace roadfuse::train {

struct PredictOptions {
  std::string kitti;                   // KITTI layout folder
  std::string split = "testing";       // or "training"
  std::string out;                     // output folder
  std::vector<std::string> overrides;  // --set on every stored config
  eval::MergeOptions merge;            // several models: weights empty = each one's validation MaxF
                                       // (weighted); thresholds empty = each one's test MaxF
                                       // threshold from the metrics.json beside it (vote, confidence)
  bool bev = false;
  bool strict = false;                 // a frame without LiDAR coverage is an error
  bool save_arrays = false;            // one model: <out>/arrays/<id>_input.npy, <id>_probability.npy
  bool force = false;                  // write into an output folder that predict did not make
  bool parallel_frames = true;         // false: one frame at a time, the network on every thread
};

// Per-frame latency by stage, in seconds (each frame's own, whether frames ran in parallel).
struct PredictSummary {
  std::size_t frames = 0;
  std::size_t models = 0;
  int workers = 1;  // frames at once
  int threads = 1;  // the network's threads per frame
  std::vector<double> read, lidar, network, write;
  double wall_seconds = 0;
};

// Writes the files above for every frame of options.kitti/options.split. Throws naming the frame
// (the first failing one in frame order) or the option; what was written stays.
PredictSummary run_predict(const std::vector<ModelSpec>& models, const PredictOptions& options);

// The MaxF threshold byte (view "perspective" or "bev") of the test scores that train and cv
// write beside a checkpoint (metrics.json). Throws naming the checkpoint when there is none.
int stored_threshold(const std::string& checkpoint, const std::string& view);

}  // namespace roadfuse::train
