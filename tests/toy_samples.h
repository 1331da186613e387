#pragma once
// Toy road scenes in memory for the trainer's tests (train/core/samples.h): one input channel,
// the road below a random horizon row (in the middle third) brighter than above it, with noise.
// A network learns them in a few epochs, so tests can check that training learns, resumes and
// agrees across ranks without a dataset on disk.
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "nn/rng.h"
#include "train/core/config.h"
#include "train/core/samples.h"

namespace roadfuse::test {

struct ToyScenes {
  int count = 8, height = 24, width = 20;
  uint64_t seed = 1;
  // Which pixels are not valid: none; the first pixel of every sample; or (i % 5) x 2 rows at the
  // top of sample i (0..8), so that the samples' valid pixel counts differ.
  enum class Invalid { none, first_pixel, top_rows } invalid = Invalid::first_pixel;
  bool mixed_categories = true;  // odd samples "um", even ones "uu"; else all "um"
};

class ToySamples : public train::SampleSet {
 public:
  explicit ToySamples(const ToyScenes& scenes) : scenes_(scenes) {
    nn::Rng rng(scenes.seed);
    const int h = scenes.height, w = scenes.width;
    for (int i = 0; i < scenes.count; ++i) {
      std::vector<float> x(static_cast<std::size_t>(h * w)), road(x.size()), valid(x.size(), 1.0f);
      const int horizon = h / 3 + static_cast<int>(rng.below(static_cast<uint32_t>(h / 3)));
      for (int r = 0; r < h; ++r)
        for (int c = 0; c < w; ++c) {
          const bool on_road = r >= horizon;
          const std::size_t k = static_cast<std::size_t>(r * w + c);
          road[k] = on_road ? 1.0f : 0.0f;
          x[k] = (on_road ? 0.7f : 0.3f) + rng.uniform(-0.15f, 0.15f);
          if (scenes.invalid == ToyScenes::Invalid::top_rows && r < (i % 5) * 2) valid[k] = 0.0f;
        }
      if (scenes.invalid == ToyScenes::Invalid::first_pixel) valid[0] = 0.0f;
      inputs_.push_back(x);
      roads_.push_back(road);
      valids_.push_back(valid);
    }
  }
  // The trainer tests' scenes: `count` samples of h x w from `seed`, one invalid pixel each,
  // categories um and uu in turn.
  ToySamples(int count, int h, int w, uint64_t seed) : ToySamples(ToyScenes{count, h, w, seed}) {}

  int64_t size() const override { return static_cast<int64_t>(inputs_.size()); }
  int channels() const override { return 1; }
  int height() const override { return scenes_.height; }
  int width() const override { return scenes_.width; }
  void copy(int64_t i, int, float* input, float* road, float* valid) const override {
    const auto k = static_cast<std::size_t>(i);
    std::copy(inputs_[k].begin(), inputs_[k].end(), input);
    std::copy(roads_[k].begin(), roads_[k].end(), road);
    std::copy(valids_[k].begin(), valids_[k].end(), valid);
  }
  // KITTI-style ids: "um_000003", "uu_000004".
  std::string source_id(int64_t i) const override {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%s_%06lld", category(i).c_str(), static_cast<long long>(i));
    return buf;
  }
  std::string category(int64_t i) const override { return scenes_.mixed_categories && i % 2 == 0 ? "uu" : "um"; }

 private:
  ToyScenes scenes_;
  std::vector<std::vector<float>> inputs_, roads_, valids_;
};

// The config the toy scenes train with: train::default_config() with one ALT input at 24x20, a
// single U-Net of depth 2 and base 4, batch 4, `epochs`, `lr`, a log record every `log_every` steps.
inline nlohmann::json toy_config_json(int epochs, double lr, int log_every = 1) {
  nlohmann::json c = train::default_config();
  c["data"]["inputs"] = {"alt"};
  c["data"]["height"] = 24;
  c["data"]["width"] = 20;
  c["model"]["topology"] = "single";
  c["model"]["depth"] = 2;
  c["model"]["base"] = 4;
  c["train"]["epochs"] = epochs;
  c["train"]["batch"] = 4;
  c["train"]["lr"] = lr;
  c["train"]["log_every"] = log_every;
  return c;
}

// Samples begin..end-1 of `set`.
inline train::Subset samples_between(const train::SampleSet& set, int64_t begin, int64_t end) {
  train::Subset s{&set, {}};
  for (int64_t i = begin; i < end; ++i) s.indices.push_back(i);
  return s;
}

}  // namespace roadfuse::test
