#pragma once
// What a training run writes for TensorBoard (train.tensorboard; eval/tensorboard.h) into
// <run>/tb/: train/loss and train/lr at every logged step (the values metrics.jsonl logs), and
// per epoch, at the global step: val/loss, val/maxf, val/precision, val/recall, val/ap (at the
// MaxF threshold, as metrics.jsonl's val_maxf) and val/overlay, the outcome on the first
// validation frame at training resolution over its camera image (eval/pictures.h). Writing
// events changes nothing else: the overlay's forward pass is in eval mode and records nothing.
// A build without the writer, or a folder it cannot write, is said once (through `say`) and the
// run goes on without events.
#include <functional>
#include <memory>
#include <string>

#include <opencv2/core.hpp>

#include "eval/metrics.h"
#include "eval/tensorboard.h"
#include "fusion/model.h"
#include "train/core/samples.h"

namespace roadfuse::train {

class TrainingEvents {
 public:
  // `dir`: the run's tb/ folder; `dataset_root`: the KITTI layout of the samples ("" shows the
  // overlay on grey).
  TrainingEvents(const std::string& dir, std::string dataset_root,
                 std::function<void(const std::string&)> say);
  bool active() const { return writer_ != nullptr; }
  void step(int64_t step, double loss, double lr);
  void validation(int64_t step, double loss, const eval::RoadMetrics& metrics);
  void overlay(int64_t step, fusion::FusionModel& model, const Subset& val, int threshold_byte);

 private:
  template <typename F>
  void guarded(F&& write);
  std::unique_ptr<eval::EventWriter> writer_;
  std::string dataset_root_;
  std::function<void(const std::string&)> say_;
  cv::Mat camera_;  // the overlay frame's image at training resolution, read once
};

}  // namespace roadfuse::train
