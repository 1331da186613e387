#pragma once
// Scoring a trained model on whole frames, as the KITTI devkit would: the probability at
// training resolution is resized (bilinear) to the frame's full resolution, quantised to 8 bits
// as a PNG would be, and compared with the full-resolution ground truth, pooled per category.
// In bird's-eye view too, when asked and the frame's calib has Tr_cam_to_road. A model trained in
// BEV (data.view "bev") is scored in BEV natively and in perspective through the way back.
#include <nlohmann/json.hpp>

#include <map>
#include <memory>
#include <string>

#include "eval/frame_truth.h"
#include "eval/metrics.h"
#include "eval/per_frame.h"
#include "fusion/model.h"
#include "train/core/samples.h"

namespace roadfuse::train {

using eval::FrameTruth;
using eval::FrameTruthCache;

struct FrameScoring {
  std::string dataset_root;     // KITTI layout root holding training/
  bool bev = false;
  // The view the model predicts in (data.view). A "bev" model's probability is the devkit's
  // bird's-eye grid at its data.bev.cell_m: it is scored natively in BEV (resized bilinearly to
  // the devkit's 0.05 m grid, quantised, against the ground truth warped to BEV with its
  // valid-area mask, whatever `bev` says), and in perspective through the way back
  // (data::BevTransform::to_perspective: pixels whose ray misses the grid score as 0).
  std::string view = "perspective";
  int pictures = 0;             // overlays to write: N frames taken in turn from each category
  std::string pictures_dir;     // where overlays, PR curves and pr_curves.json go
  std::string title;            // what the PR-curve pictures name (the model and fold)
  int batch = 4;
  FrameTruthCache* truth = nullptr;  // optional: reuse ground truth and BEV transforms by frame id
  std::vector<cv::Mat>* maps = nullptr;  // optional: each sample's full-resolution probability
                                         // bytes (what the devkit PNG would hold), in subset order
  std::vector<eval::FrameCounts>* frames = nullptr;  // optional: each sample's counts per byte
                                                     // (eval/per_frame.h), in subset order
};

struct FrameScores {
  eval::RoadEvaluator perspective;
  eval::RoadEvaluator bev;  // empty when not asked or no calib allowed it
};

// Scores `model` on the samples of `subset`, one per frame (test samples are originals).
FrameScores score_frames(fusion::FusionModel& model, const Subset& subset,
                         const FrameScoring& options);

// {"perspective": {"um": {...}, ..., "all": {...}}, "bev": {...}} with every RoadMetrics field.
nlohmann::json scores_to_json(const FrameScores& scores);

}  // namespace roadfuse::train
