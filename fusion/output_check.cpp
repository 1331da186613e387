#include "fusion/output_check.h"

#include <algorithm>
#include <cstdio>
#include <iostream>
#include <stdexcept>

#include "data/modality.h"
#include "nn/autograd.h"
#include "nn/finite.h"
#include "nn/observer.h"

namespace roadfuse::fusion {

namespace {

class FirstNonFinite : public nn::ForwardObserver {
 public:
  void layer(const std::string& path, std::string_view type, const nn::Tensor& output, int64_t,
             int64_t, std::string_view) override {
    if (!found.empty() || !output.defined()) return;
    const std::string bad = nn::non_finite_value(output.data(), output.numel());
    if (!bad.empty()) found = path + " (" + std::string(type) + "): " + bad;
  }
  bool wants_pre_activations() const override { return true; }
  std::string found;
};

bool constant(const float* v, int64_t n) {
  return n > 0 && std::all_of(v, v + n, [&](float x) { return x == v[0]; });
}

}  // namespace

std::string first_non_finite_layer(FusionModel& model, const nn::Tensor& input) {
  nn::NoGradGuard no_grad;
  FirstNonFinite observer;
  model.forward(input, observer);
  return observer.found;
}

void check_frame_logits(FusionModel& model, const nn::Tensor& input, const nn::Tensor& logits,
                        const std::vector<std::string>& frames) {
  const int64_t n = input.size(0), h = input.size(2), w = input.size(3);
  const int64_t plane = h * w;
  const int64_t out_plane = logits.numel() / std::max<int64_t>(1, logits.size(0));
  const nn::Tensor& x = input;
  const nn::Tensor& y = logits;
  for (int64_t k = 0; k < n; ++k) {
    const float* out = y.data() + k * out_plane;
    const std::string bad = nn::non_finite_value(out, out_plane);
    bool flat = false;
    if (bad.empty() && constant(out, out_plane)) {
      // Judged only when every modality the model reads has content in this frame.
      bool content = true;
      int channel = 0;
      for (const std::string& m : model.modalities()) {
        const int c = data::modality(m).channels;
        bool varies = false;
        for (int j = 0; j < c && !varies; ++j)
          varies = !constant(x.data() + (k * x.size(1) + channel + j) * plane, plane);
        content = content && varies;
        channel += c;
      }
      flat = content;
    }
    if (bad.empty() && !flat) continue;
    const std::string frame = k < static_cast<int64_t>(frames.size()) ? frames[k] : "#" + std::to_string(k);
    const int64_t sample = x.size(1) * plane;
    nn::Tensor one = nn::Tensor::empty({1, x.size(1), h, w});
    std::copy_n(x.data() + k * sample, sample, one.data());
    const std::string layer = first_non_finite_layer(model, one);
    char value[32];
    std::snprintf(value, sizeof value, "%.9g", static_cast<double>(out[0]));
    if (bad.empty() && layer.empty()) {
      // Every layer finite: a model whose ReLUs are all dead (a degenerate, not a damaged one).
      std::cerr << ("roadfuse: warning: frame " + frame + ": the model's logits are " + value +
                    " at every pixel of a frame with image and LiDAR content, with every layer's "
                    "output finite: a degenerate model (its road map is one value)\n");
      continue;
    }
    throw std::runtime_error(
        "frame " + frame + ": the model's logits " +
        (bad.empty() ? "are " + std::string(value) + " at every pixel of a frame with image and LiDAR content"
                     : "hold " + bad) +
        (layer.empty() ? std::string("; every layer's output is finite")
                       : "; the first layer whose output is not finite is " + layer) +
        ": the checkpoint's weights cannot give a road map (a damaged or edited checkpoint, or a "
        "diverged training run)");
  }
}

}  // namespace roadfuse::fusion
