#include "nn/conv_algorithm.h"

#include <algorithm>
#include <chrono>
#include <limits>
#include <mutex>
#include <sstream>
#include <stdexcept>

#include "nn/conv_winograd.h"
#include "nn/rng.h"
#include "nn/tensor.h"

namespace roadfuse::nn {

namespace {

thread_local ConvAlgorithm g_algorithm = ConvAlgorithm::direct;
thread_local ConvShapeRecorder* g_recorder = nullptr;

std::mutex g_table_mutex;
ConvAlgorithmChoices g_table;
int g_measurements = 0;

Buffer random_buffer(int64_t n, Rng& rng) {
  Buffer b(static_cast<std::size_t>(n));
  for (int64_t i = 0; i < n; ++i) b.data()[i] = rng.uniform(-1.0f, 1.0f);
  return b;
}

}  // namespace

const char* conv_algorithm_name(ConvAlgorithm algorithm) {
  switch (algorithm) {
    case ConvAlgorithm::winograd: return "winograd";
    case ConvAlgorithm::automatic: return "auto";
    case ConvAlgorithm::direct: break;
  }
  return "direct";
}

ConvAlgorithm conv_algorithm_from_name(const std::string& name) {
  if (name == "direct") return ConvAlgorithm::direct;
  if (name == "winograd") return ConvAlgorithm::winograd;
  if (name == "auto") return ConvAlgorithm::automatic;
  throw std::invalid_argument("conv_algorithm: \"" + name +
                              "\" is none of \"direct\", \"winograd\", \"auto\"");
}

ConvAlgorithm conv_algorithm() { return g_algorithm; }

ConvAlgorithmGuard::ConvAlgorithmGuard(ConvAlgorithm algorithm) : previous_(g_algorithm) {
  g_algorithm = algorithm;
}

ConvAlgorithmGuard::~ConvAlgorithmGuard() { g_algorithm = previous_; }

std::string conv_shape_key(const ConvGeometry& g) {
  std::ostringstream key;  // (a chain of string + trips a GCC 12 -Wrestrict false positive)
  key << "C" << g.C << " O" << g.O << " K" << g.K << " p" << g.padding;
  return key.str();
}

void set_conv_algorithm_choices(const ConvAlgorithmChoices& choices) {
  for (const auto& [key, algorithm] : choices)
    if (algorithm == ConvAlgorithm::automatic)
      throw std::invalid_argument("conv_algorithm choices: \"" + key +
                                  "\": a choice is \"direct\" or \"winograd\", not \"auto\"");
  const std::lock_guard<std::mutex> lock(g_table_mutex);
  g_table = choices;
}

ConvAlgorithmChoices conv_algorithm_choices() {
  const std::lock_guard<std::mutex> lock(g_table_mutex);
  return g_table;
}

int conv_algorithm_measurements() {
  const std::lock_guard<std::mutex> lock(g_table_mutex);
  return g_measurements;
}

bool conv2d_uses_winograd(const ConvGeometry& g) {
  if (!conv2d_winograd_supported(g)) return false;
  switch (g_algorithm) {
    case ConvAlgorithm::direct: return false;
    case ConvAlgorithm::winograd: return true;
    case ConvAlgorithm::automatic: break;
  }
  const std::string key = conv_shape_key(g);
  {
    const std::lock_guard<std::mutex> lock(g_table_mutex);
    const auto it = g_table.find(key);
    if (it != g_table.end()) return it->second == ConvAlgorithm::winograd;
  }
  if (g_recorder) return false;  // listing shapes, not running them
  const ConvAlgorithm chosen = measure_conv_algorithm(g);
  const std::lock_guard<std::mutex> lock(g_table_mutex);
  ++g_measurements;
  // Another thread may have measured the same shape meanwhile: the first entry stays.
  return g_table.emplace(key, chosen).first->second == ConvAlgorithm::winograd;
}

ConvAlgorithm measure_conv_algorithm(const ConvGeometry& g, int reps) {
  if (!conv2d_winograd_supported(g)) return ConvAlgorithm::direct;
  Rng rng(0x57696e6f);
  const Buffer x = random_buffer(int64_t{g.N} * g.C * g.H * g.W, rng);
  const Buffer w = random_buffer(int64_t{g.O} * g.C * g.K * g.K, rng);
  const Buffer dy = random_buffer(int64_t{g.N} * g.O * g.OH * g.OW, rng);
  Buffer y(static_cast<std::size_t>(int64_t{g.N} * g.O * g.OH * g.OW));
  Buffer dx(x.size()), dw(w.size());
  std::fill(dx.data(), dx.data() + dx.size(), 0.0f);  // the backward adds into them
  std::fill(dw.data(), dw.data() + dw.size(), 0.0f);
  const auto seconds = [&](bool winograd) {
    double best = std::numeric_limits<double>::infinity();
    for (int rep = 0; rep <= std::max(1, reps); ++rep) {  // rep 0 warms up
      const auto start = std::chrono::steady_clock::now();
      if (winograd) {
        conv2d_forward_winograd(x.data(), w.data(), nullptr, y.data(), g);
        conv2d_backward_winograd(x.data(), w.data(), dy.data(), dx.data(), dw.data(), nullptr, g);
      } else {
        conv2d_forward(x.data(), w.data(), nullptr, y.data(), g);
        conv2d_backward(x.data(), w.data(), dy.data(), dx.data(), dw.data(), nullptr, g);
      }
      const std::chrono::duration<double> took = std::chrono::steady_clock::now() - start;
      if (rep > 0) best = std::min(best, took.count());
    }
    return best;
  };
  const double direct = seconds(false);
  const double winograd = seconds(true);
  return winograd < direct ? ConvAlgorithm::winograd : ConvAlgorithm::direct;
}

ConvShapeRecorder::ConvShapeRecorder() : previous_(g_recorder) { g_recorder = this; }
ConvShapeRecorder::~ConvShapeRecorder() { g_recorder = previous_; }
ConvShapeRecorder* active_conv_shape_recorder() { return g_recorder; }

}  // namespace roadfuse::nn
