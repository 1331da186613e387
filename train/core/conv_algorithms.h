#pragma once
// train.conv_algorithm "auto": the per-layer choices of a run (nn/conv_algorithm.h), measured once
// and recorded in <run>/conv_algorithms.json, so that a rerun, a resume, every rank and the
// inference commands on the run (eval, predict, ...) use the same kernels and get the same bits.
//
// The file: {"layers": {"C32 O32 K3 p1": "winograd", ...}, "threads": 2, "measured": "..."},
// written atomically; "layers" is what is read back, the rest says how it was measured.
#include <string>

#include "fusion/model.h"
#include "nn/conv_algorithm.h"
#include "train/runs/distributed.h"

namespace roadfuse::train {

inline constexpr const char* kConvAlgorithmsFile = "conv_algorithms.json";

// Reads a conv_algorithms.json; throws std::runtime_error naming the file and the field.
nn::ConvAlgorithmChoices read_conv_algorithms(const std::string& path);
void write_conv_algorithms(const std::string& path, const nn::ConvAlgorithmChoices& choices);

// For a model with conv_algorithm auto (nothing otherwise): the group's root reads
// <run_dir>/conv_algorithms.json if it is there, lists the model's convs on an input of
// [batch, model.input_channels(), height, width] (a forward without arithmetic), measures the
// shapes the file lacks (all of them in a fresh run) and, when it measured any, writes the file;
// it sends the table to the other ranks, and every rank installs it (set_conv_algorithm_choices).
// Returns how many shapes were measured.
int prepare_conv_algorithms(fusion::FusionModel& model, int batch, int height, int width,
                            const std::string& run_dir, const Communicator& group);

// For the inference commands: installs <run_dir>/conv_algorithms.json when the model runs auto
// and the file is there (shapes it lacks are measured when they first run). Returns true if read.
bool load_conv_algorithms(const fusion::ModelOptions& model, const std::string& run_dir);

}  // namespace roadfuse::train
