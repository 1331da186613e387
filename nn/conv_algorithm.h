#pragma once
// Which algorithm the fp32 stride-1 3x3 convs run (train.conv_algorithm, docs/CONFIG.md):
//   direct:   the direct kernels (nn/conv_direct.h), the default;
//   winograd: Winograd F(2x2, 3x3) (nn/conv_winograd.h, kWinogradForwardTile) for every conv it takes (3x3, stride 1,
//             dilation 1, padding <= 2), forward and both gradients;
//   auto:     per layer shape, whichever of the two measure_conv_algorithm() found faster. The
//             choices sit in one process-wide table (set_conv_algorithm_choices), which the
//             trainer fills once per run and records in the run folder (conv_algorithms.json),
//             so a rerun, a resume, every rank and the inference commands use the same kernels.
//             A shape missing from the table is measured when it first runs and added.
// Other geometries, and every conv in bf16 (nn/precision.h), run as before whatever the setting.
//
// The setting is per thread and scoped like the precision: conv2d and conv2d_relu read it when
// they run, and their backward uses the algorithm their forward ran with.
#include <map>
#include <string>
#include <vector>

#include "nn/conv_kernels.h"

namespace roadfuse::nn {

enum class ConvAlgorithm { direct, winograd, automatic };

// "direct", "winograd", "auto"; conv_algorithm_from_name throws std::invalid_argument on another.
const char* conv_algorithm_name(ConvAlgorithm algorithm);
ConvAlgorithm conv_algorithm_from_name(const std::string& name);

// The calling thread's setting (direct unless a ConvAlgorithmGuard is alive).
ConvAlgorithm conv_algorithm();

class ConvAlgorithmGuard {
 public:
  explicit ConvAlgorithmGuard(ConvAlgorithm algorithm);
  ~ConvAlgorithmGuard();
  ConvAlgorithmGuard(const ConvAlgorithmGuard&) = delete;
  ConvAlgorithmGuard& operator=(const ConvAlgorithmGuard&) = delete;

 private:
  ConvAlgorithm previous_;
};

// A layer's shape as auto's table knows it: "C<in> O<out> K3 p<padding>". The spatial size and
// the batch are not part of it: the cost ratio of the two algorithms follows the channels, and
// the inference commands run other image sizes than training's crops.
std::string conv_shape_key(const ConvGeometry& g);

// Auto's table: shape key -> direct or winograd (never automatic).
using ConvAlgorithmChoices = std::map<std::string, ConvAlgorithm>;
void set_conv_algorithm_choices(const ConvAlgorithmChoices& choices);  // replaces the table
ConvAlgorithmChoices conv_algorithm_choices();
// How many shapes auto measured since the process started (tests: a reused table measures none).
int conv_algorithm_measurements();

// True when the fp32 conv2d g runs on the Winograd kernels under the calling thread's setting (in
// auto, measuring g first if its shape is not in the table).
bool conv2d_uses_winograd(const ConvGeometry& g);

// Times forward + backward (dx, dw) of g on both algorithms, `reps` runs each after a warm-up,
// and returns the faster (by the minimum); direct where Winograd does not take g.
ConvAlgorithm measure_conv_algorithm(const ConvGeometry& g, int reps = 3);

// While alive, conv2d and conv2d_relu on the calling thread append their fp32 geometries here
// (also under ShapesOnlyGuard), and auto measures nothing: how the trainer lists a model's layers.
class ConvShapeRecorder {
 public:
  ConvShapeRecorder();
  ~ConvShapeRecorder();
  ConvShapeRecorder(const ConvShapeRecorder&) = delete;
  ConvShapeRecorder& operator=(const ConvShapeRecorder&) = delete;
  const std::vector<ConvGeometry>& shapes() const { return shapes_; }
  void add(const ConvGeometry& g) { shapes_.push_back(g); }

 private:
  std::vector<ConvGeometry> shapes_;
  ConvShapeRecorder* previous_;
};
// The calling thread's recorder, or nullptr.
ConvShapeRecorder* active_conv_shape_recorder();

}  // namespace roadfuse::nn
