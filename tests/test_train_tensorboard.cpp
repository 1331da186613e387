// A tiny training run's TensorBoard file (train/core/training_events.h), read back with the framing
// and CRCs checked and each Event parsed (tests/tfevents.h): the tags, steps and values are those
// metrics.jsonl logged, the overlay is a PNG of the training size, and the files change nothing
// else the run writes.
#include <catch2/catch.hpp>

#include <opencv2/imgcodecs.hpp>

#include <filesystem>
#include <map>
#include <unistd.h>

#include "nn/atomic_file.h"
#include "nn/rng.h"
#include "nn/threads.h"
#include "train/core/config.h"
#include "train/core/metrics_log.h"
#include "train/core/trainer.h"
#include "tests/toy_samples.h"

#if defined(ROADFUSE_WITH_TENSORBOARD)
#include "tfevents.h"
#endif

using namespace roadfuse;
namespace fs = std::filesystem;

namespace {

train::TrainOptions options(const std::string& name, bool tensorboard) {
  nlohmann::json c = test::toy_config_json(3, 3e-3, 2);
  c["train"]["schedule"] = "cosine";  // the lr changes between epochs
  c["train"]["tensorboard"] = tensorboard;
  train::TrainOptions o;
  o.config = train::run_config(c, "toy config");
  const fs::path dir = fs::temp_directory_path() / ("roadfuse_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  o.out_dir = dir.string();
  return o;
}

}  // namespace

TEST_CASE("tensorboard: training writes what metrics.jsonl logs, and nothing else changes",
          "[train][tensorboard]") {
  nn::set_num_threads(2);
  const test::ToySamples samples({20, 24, 20, 5, test::ToyScenes::Invalid::none, false});
  const train::Subset train_set = test::samples_between(samples, 0, 16), val = test::samples_between(samples, 16, 20);
  const train::TrainOptions with = options("tb_on", true), without = options("tb_off", false);
  REQUIRE(train::train_model(with, train_set, val).finished);
  REQUIRE(train::train_model(without, train_set, val).finished);
  CHECK_FALSE(fs::exists(without.out_dir + "/tb"));
  // Events or not, the same weights and logs: the checkpoints' tensor bytes after the header
  // (whose config says train.tensorboard), and metrics.jsonl.
  const auto tensor_bytes = [](const std::string& path) {
    const std::string bytes = nn::read_file(path);
    uint64_t header = 0;
    for (int i = 7; i >= 0; --i) header = (header << 8) | static_cast<unsigned char>(bytes.at(static_cast<std::size_t>(i)));
    return bytes.substr(8 + header);
  };
  for (const char* f : {"last.safetensors", "best.safetensors"})
    CHECK(tensor_bytes(with.out_dir + "/" + f) == tensor_bytes(without.out_dir + "/" + f));
  CHECK(nn::read_file(with.out_dir + "/metrics.jsonl") == nn::read_file(without.out_dir + "/metrics.jsonl"));

#if defined(ROADFUSE_WITH_TENSORBOARD)
  const std::vector<tensorboard::Event> events = test::read_events(test::event_file(with.out_dir + "/tb"));
  REQUIRE(!events.empty());
  CHECK(events.front().file_version() == "brain.Event:2");
  // (tag, step) -> value, each written once.
  std::map<std::pair<std::string, int64_t>, float> scalars;
  std::vector<std::pair<int64_t, tensorboard::Summary::Image>> images;
  for (std::size_t i = 1; i < events.size(); ++i) {
    REQUIRE(events[i].has_summary());
    for (const auto& v : events[i].summary().value()) {
      if (v.has_image()) {
        CHECK(v.tag() == "val/overlay");
        images.emplace_back(events[i].step(), v.image());
      } else {
        REQUIRE(v.value_case() == tensorboard::Summary::Value::kSimpleValue);
        CHECK(scalars.emplace(std::make_pair(v.tag(), events[i].step()), v.simple_value()).second);
      }
    }
  }
  const train::MetricsLog log(with.out_dir);
  std::size_t expected = 0;
  std::vector<int64_t> epoch_steps;
  for (const nlohmann::json& r : log.records()) {
    const int64_t step = r.at("step");
    INFO(r.dump());
    if (r.at("kind") == "step") {
      CHECK(scalars.at({"train/loss", step}) == static_cast<float>(r.at("loss").get<double>()));
      CHECK(scalars.at({"train/lr", step}) == static_cast<float>(r.at("lr").get<double>()));
      expected += 2;
    } else {
      epoch_steps.push_back(step);
      CHECK(scalars.at({"val/maxf", step}) == static_cast<float>(r.at("val_maxf").get<double>()));
      CHECK(scalars.at({"val/loss", step}) == static_cast<float>(r.at("val_loss").get<double>()));
      CHECK(scalars.at({"val/ap", step}) == static_cast<float>(r.at("val_ap").get<double>()));
      // MaxF is the F-measure of the precision and recall at its threshold.
      const double p = scalars.at({"val/precision", step}), rec = scalars.at({"val/recall", step});
      CHECK(2 * p * rec / (p + rec) == Approx(r.at("val_maxf").get<double>()).epsilon(1e-5));
      expected += 5;
    }
  }
  CHECK(epoch_steps == std::vector<int64_t>{4, 8, 12});  // 16 samples, batch 4, 3 epochs
  CHECK(scalars.size() == expected);
  CHECK(scalars.size() == 2 * 6 + 5 * 3);  // 12 steps logged every 2
  REQUIRE(images.size() == 3);
  for (std::size_t e = 0; e < images.size(); ++e) {
    CHECK(images[e].first == epoch_steps[e]);
    const tensorboard::Summary::Image& image = images[e].second;
    CHECK(image.height() == 24);
    CHECK(image.width() == 20);
    const std::string& png = image.encoded_image_string();
    const cv::Mat decoded = cv::imdecode(std::vector<uchar>(png.begin(), png.end()), cv::IMREAD_COLOR);
    REQUIRE_FALSE(decoded.empty());
    CHECK(decoded.rows == 24);
    CHECK(decoded.cols == 20);
  }
#else
  CHECK_FALSE(fs::exists(with.out_dir + "/tb"));
  WARN("built without protoc/libprotobuf: no event files to read back");
#endif
  fs::remove_all(with.out_dir);
  fs::remove_all(without.out_dir);
}
