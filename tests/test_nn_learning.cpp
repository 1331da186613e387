#include <catch2/catch.hpp>

#include <cmath>
#include <memory>
#include <vector>

#include "nn/autograd.h"
#include "nn/layers.h"
#include "nn/ops.h"
#include "nn/optim.h"
#include "nn/rng.h"
#include "nn/threads.h"

using namespace roadfuse::nn;

namespace {

// conv3x3 -> relu -> conv3x3 -> relu -> conv1x1: a 5x5 receptive field, enough to tell a
// bright disk from pixel noise.
class TinySegNet : public Module {
 public:
  explicit TinySegNet(Rng& rng) {
    conv1 = register_module("conv1", std::make_shared<Conv2d>(1, 8, 3, rng, Conv2dOptions{.padding = 1}));
    conv2 = register_module("conv2", std::make_shared<Conv2d>(8, 8, 3, rng, Conv2dOptions{.padding = 1}));
    head = register_module("head", std::make_shared<Conv2d>(8, 1, 1, rng));
  }
  Tensor forward(const Tensor& x) const {
    return head->forward(relu(conv2->forward(relu(conv1->forward(x)))));
  }
  std::shared_ptr<Conv2d> conv1, conv2, head;
};

struct ToyData {
  Tensor images, masks;
};

// Noisy images of one bright disk each; the mask is the disk.
ToyData make_disks(Rng& rng, int count, int size) {
  ToyData d{Tensor::zeros({count, 1, size, size}), Tensor::zeros({count, 1, size, size})};
  for (int n = 0; n < count; ++n) {
    const float cy = rng.uniform(4.0f, size - 4.0f), cx = rng.uniform(4.0f, size - 4.0f);
    const float radius = rng.uniform(2.5f, 4.5f);
    for (int y = 0; y < size; ++y)
      for (int x = 0; x < size; ++x) {
        const int64_t i = (static_cast<int64_t>(n) * size + y) * size + x;
        const bool inside = (y - cy) * (y - cy) + (x - cx) * (x - cx) <= radius * radius;
        d.masks.data()[i] = inside ? 1.0f : 0.0f;
        d.images.data()[i] = (inside ? 1.0f : 0.0f) + static_cast<float>(rng.normal(0.0, 0.2));
      }
  }
  return d;
}

// Trains from `seed` with Adam on a fixed batch; returns the loss of every step.
std::vector<float> train_losses(uint64_t seed, int steps) {
  Rng rng(seed);
  const ToyData data = make_disks(rng, 8, 16);
  TinySegNet net(rng);
  Adam adam(net.named_parameters(), {.lr = 0.02});
  std::vector<float> losses;
  for (int s = 0; s < steps; ++s) {
    adam.zero_grad();
    Tensor loss = binary_cross_entropy_with_logits(net.forward(data.images), data.masks);
    losses.push_back(loss.item());
    loss.backward();
    adam.step();
  }
  return losses;
}

// One thread: the test stays fast on a shared, busy machine (OpenMP barriers between two
// threads competing with other jobs for two cores cost far more than these tiny convs).
struct SingleThread {
  int previous = num_threads();
  SingleThread() { set_num_threads(1); }
  ~SingleThread() { set_num_threads(previous); }
};

}  // namespace

TEST_CASE("nn: a small conv net learns a toy segmentation task, reproducibly", "[nn][learning]") {
  SingleThread single_thread;
  const int steps = 60;
  const std::vector<float> first = train_losses(7, steps);
  INFO("initial loss " << first.front() << ", final loss " << first.back());
  REQUIRE(std::isfinite(first.back()));
  REQUIRE(first.back() * 10.0f <= first.front());
  REQUIRE(autograd::tape_size() == 0);

  // Same seed: bit-identical losses, every step.
  const std::vector<float> second = train_losses(7, steps);
  REQUIRE(second == first);
  // Another seed: other data and initialisation, so other numbers (the match above means something).
  const std::vector<float> other = train_losses(8, 20);
  REQUIRE(std::vector<float>(first.begin(), first.begin() + 20) != other);
}
