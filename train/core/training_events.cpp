#include "train/core/training_events.h"

#include <opencv2/imgproc.hpp>

#include <stdexcept>
#include <vector>

#include "data/kitti.h"
#include "eval/pictures.h"
#include "train/core/trainer.h"

namespace roadfuse::train {

TrainingEvents::TrainingEvents(const std::string& dir, std::string dataset_root,
                               std::function<void(const std::string&)> say)
    : dataset_root_(std::move(dataset_root)), say_(std::move(say)) {
  if (!eval::tensorboard_available()) {
    say_("train.tensorboard: " + eval::tensorboard_unavailable_reason());
    return;
  }
  try {
    writer_ = std::make_unique<eval::EventWriter>(dir);
  } catch (const std::exception& e) {
    say_(std::string("train.tensorboard: no event files: ") + e.what());
  }
}

template <typename F>
void TrainingEvents::guarded(F&& write) {
  if (!writer_) return;
  try {
    write();
  } catch (const std::exception& e) {
    say_(std::string("train.tensorboard: ") + e.what() + "; no more events written");
    writer_.reset();
  }
}

void TrainingEvents::step(int64_t step, double loss, double lr) {
  guarded([&] {
    writer_->scalar("train/loss", step, loss);
    writer_->scalar("train/lr", step, lr);
  });
}

void TrainingEvents::validation(int64_t step, double loss, const eval::RoadMetrics& m) {
  guarded([&] {
    writer_->scalar("val/loss", step, loss);
    writer_->scalar("val/maxf", step, m.maxf);
    writer_->scalar("val/precision", step, m.precision);
    writer_->scalar("val/recall", step, m.recall);
    writer_->scalar("val/ap", step, m.ap);
  });
}

void TrainingEvents::overlay(int64_t step, fusion::FusionModel& model, const Subset& val,
                             int threshold_byte) {
  guarded([&] {
    const SampleSet& set = *val.set;
    int64_t sample = -1;
    for (int64_t i : val.indices)
      if (set.is_original(i)) {
        sample = i;
        break;
      }
    if (sample < 0) return;
    const int h = set.height(), w = set.width();
    const std::size_t plane = static_cast<std::size_t>(h) * static_cast<std::size_t>(w);
    std::vector<float> input(plane * static_cast<std::size_t>(set.channels())), road(plane), valid(plane);
    set.copy(sample, -1, input.data(), road.data(), valid.data());
    cv::Mat road8, valid8;
    cv::Mat(h, w, CV_32F, road.data()).convertTo(road8, CV_8U);
    cv::Mat(h, w, CV_32F, valid.data()).convertTo(valid8, CV_8U);
    const std::vector<cv::Mat> prob = predict_subset(model, Subset{val.set, {sample}}, 0, 1);
    const std::string id = set.source_id(sample);
    if (camera_.empty()) {
      cv::Mat image;
      try {
        if (!dataset_root_.empty())
          image = data::read_image(data::KittiLayout(dataset_root_, "training").image_path(id));
      } catch (const std::exception&) {
        image.release();  // shown on grey instead
      }
      if (image.empty()) camera_ = cv::Mat(h, w, CV_8UC3, cv::Scalar(128, 128, 128));
      else cv::resize(image, camera_, cv::Size(w, h), 0, 0, cv::INTER_AREA);
    }
    writer_->image("val/overlay", step,
                   eval::overlay_outcome(camera_, prob.front(), road8, valid8, threshold_byte, 0.5, id));
  });
}

}  // namespace roadfuse::train
