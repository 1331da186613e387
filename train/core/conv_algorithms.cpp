#include "train/core/conv_algorithms.h"

#include <nlohmann/json.hpp>

#include <cstdio>
#include <filesystem>
#include <set>
#include <stdexcept>

#include "nn/atomic_file.h"
#include "nn/autograd.h"
#include "nn/conv_winograd.h"
#include "nn/ops.h"
#include "nn/threads.h"

namespace fs = std::filesystem;

namespace roadfuse::train {

namespace {

nn::ConvAlgorithmChoices choices_from_json(const nlohmann::json& j, const std::string& what) {
  if (!j.is_object() || !j.contains("layers") || !j["layers"].is_object())
    throw std::runtime_error(what + ": expected an object with \"layers\": {\"<shape>\": "
                             "\"direct\" | \"winograd\", ...}");
  nn::ConvAlgorithmChoices choices;
  for (const auto& [key, value] : j["layers"].items()) {
    const std::string field = what + ": layers.\"" + key + "\"";
    if (!value.is_string() ||
        (value.get<std::string>() != "direct" && value.get<std::string>() != "winograd"))
      throw std::runtime_error(field + ": expected \"direct\" or \"winograd\", got " + value.dump());
    choices[key] = nn::conv_algorithm_from_name(value.get<std::string>());
  }
  return choices;
}

nlohmann::json choices_to_json(const nn::ConvAlgorithmChoices& choices) {
  nlohmann::json layers = nlohmann::json::object();
  for (const auto& [key, algorithm] : choices) layers[key] = nn::conv_algorithm_name(algorithm);
  return {{"layers", layers},
          {"threads", nn::num_threads()},
          {"measured", "forward + input and weight gradients of each shape, direct against "
                       "Winograd (nn/conv_winograd.h), the faster of 3 runs each (train.conv_algorithm auto)"}};
}

}  // namespace

nn::ConvAlgorithmChoices read_conv_algorithms(const std::string& path) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(nn::read_file(path));
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(path + ": not valid JSON: " + e.what());
  }
  return choices_from_json(j, path);
}

void write_conv_algorithms(const std::string& path, const nn::ConvAlgorithmChoices& choices) {
  nn::write_file_atomic(path, choices_to_json(choices).dump(2) + "\n");
}

int prepare_conv_algorithms(fusion::FusionModel& model, int batch, int height, int width,
                            const std::string& run_dir, const Communicator& group) {
  if (model.options().conv_algorithm != nn::ConvAlgorithm::automatic) return 0;
  const std::string path = (fs::path(run_dir) / kConvAlgorithmsFile).string();
  int measured = 0;
  nlohmann::json table;
  if (group.is_root()) {
    nn::ConvAlgorithmChoices choices;
    if (fs::exists(path)) choices = read_conv_algorithms(path);
    std::vector<nn::ConvGeometry> shapes;
    {
      // The convs of one training forward, without their arithmetic; in eval mode, so that no
      // batch-norm statistics or dropout draws move (the trainer sets train mode per epoch).
      model.eval();
      const nn::NoGradGuard no_grad;
      const nn::ShapesOnlyGuard shapes_only;
      const nn::ConvShapeRecorder recorder;
      model.forward(nn::Tensor::zeros({batch, model.input_channels(), height, width}));
      shapes = recorder.shapes();
    }
    for (const nn::ConvGeometry& g : shapes) {
      const std::string key = nn::conv_shape_key(g);
      if (!nn::conv2d_winograd_supported(g) || choices.count(key)) continue;
      choices[key] = nn::measure_conv_algorithm(g);
      ++measured;
    }
    if (measured > 0) write_conv_algorithms(path, choices);
    table = choices_to_json(choices);
  }
  group.broadcast(table);
  nn::set_conv_algorithm_choices(choices_from_json(table, path));
  return measured;
}

bool load_conv_algorithms(const fusion::ModelOptions& model, const std::string& run_dir) {
  if (model.conv_algorithm != nn::ConvAlgorithm::automatic) return false;
  const std::string path = (fs::path(run_dir) / kConvAlgorithmsFile).string();
  if (!fs::exists(path)) return false;
  nn::set_conv_algorithm_choices(read_conv_algorithms(path));
  return true;
}

}  // namespace roadfuse::train
