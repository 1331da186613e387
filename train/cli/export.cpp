// `roadfuse export`: a checkpoint's whole network as an ONNX model (fusion/onnx_export.h), and
// with --sample a deterministic input and roadfuse's own outputs for it, so that any ONNX
// runtime can check the export (scripts/check_onnx.sh).
#include <cstdio>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <system_error>

#include <nlohmann/json.hpp>

#include "data/kitti.h"
#include "data/npy.h"
#include "fusion/onnx_export.h"
#include "nn/atomic_file.h"
#include "nn/autograd.h"
#include "nn/ops.h"
#include "nn/rng.h"
#include "train/apply/models.h"
#include "train/cli/cli.h"
#include "train/cli/options.h"
#include "train/core/outputs.h"

namespace {

struct ExportArgs {
  roadfuse::cli::ModelArgs models;
  std::string onnx;
  int64_t height = 0;
  int64_t width = 0;
  bool no_logits = false;
  std::string sample;
  bool force = false;
};

// What `export --onnx` writes: an ONNX model carrying roadfuse's metadata.
bool is_roadfuse_onnx(const std::string& path) {
  try {
    return roadfuse::nn::read_file(path).find("roadfuse.topology") != std::string::npos;
  } catch (const std::exception&) {
    return false;
  }
}

constexpr int64_t kSampleBatch = 2;     // > 1, so a runtime's dynamic batch is exercised
constexpr uint64_t kSampleSeed = 2024;  // the sample input's values: U(-1, 1) from nn::Rng

// --sample DIR: <input>.npy per ONNX input, logits.npy and probability.npy from roadfuse's forward
// on them, and sample.json naming the files.
void write_sample(const std::string& dir, const std::string& onnx_path,
                  roadfuse::fusion::FusionModel& model, int64_t height, int64_t width) {
  using namespace roadfuse;
  train::mark_output_folder(dir, "--sample", "export");
  nn::Tensor input = nn::Tensor::empty({kSampleBatch, model.input_channels(), height, width});
  nn::Rng rng(kSampleSeed);
  float* values = input.data();
  for (int64_t i = 0; i < input.numel(); ++i) values[i] = rng.uniform(-1.0f, 1.0f);
  nn::Tensor logits, probability;
  {
    nn::NoGradGuard no_grad;
    logits = fusion::onnx_graph_forward(model, input);  // fp32, as the graph (not a bf16 forward)
    probability = nn::sigmoid(logits);
  }
  // Lists, so that the inputs keep the model's order.
  nlohmann::json manifest = {{"model", onnx_path}, {"inputs", nlohmann::json::array()},
                             {"outputs", nlohmann::json::array()}};
  for (const auto& in : fusion::onnx_inputs(model)) {
    const nn::Tensor part =
        in.channel_begin == 0 && in.channel_end == model.input_channels()
            ? input
            : nn::slice_channels(input, in.channel_begin, in.channel_end);
    data::write_npy(dir + "/" + in.name + ".npy", part.shape(), part.data());
    manifest["inputs"].push_back({{"name", in.name}, {"file", in.name + ".npy"}});
  }
  for (const auto& [name, tensor] : {std::pair{"logits", logits}, std::pair{"probability", probability}}) {
    data::write_npy(dir + "/" + name + ".npy", tensor.shape(), tensor.data());
    manifest["outputs"].push_back({{"name", name}, {"file", std::string(name) + ".npy"}});
  }
  nn::write_file_atomic(dir + "/sample.json", manifest.dump(2) + "\n");
}

const roadfuse::cli::Registrar reg{"export", 57, roadfuse::cli::Mpi::one_process, [](CLI::App& app) {
  auto a = std::make_shared<ExportArgs>();
  auto* cmd = app.add_subcommand(
      "export",
      "Write a checkpoint's whole network as an ONNX model (opset 13): one input \"input\" [batch,\n"
      "C, H, W] for single and early fusion, one per stream (\"rgb\", \"adi\") otherwise; outputs\n"
      "\"probability\" (the sigmoid) and \"logits\" [batch, 1, H, W]; batch is dynamic, H x W is\n"
      "data.height x data.width of the stored config unless --height/--width say otherwise.\n"
      "--sample DIR also writes a fixed input and roadfuse's outputs for it as .npy files, for\n"
      "checking the model in any runtime (scripts/check_onnx.sh). docs/INTEROP.md has the details.\n"
      "Example: roadfuse export runs/demo_cv/fold_0/best.safetensors --onnx model.onnx");
  roadfuse::cli::add_model_options(cmd, a->models, /*one=*/true);
  cmd->add_option("--onnx", a->onnx, "The ONNX file to write")->required();
  cmd->add_option("--height", a->height, "Input height (default data.height)")
      ->check(roadfuse::cli::whole_number_in(1, 1 << 20, "an input height in pixels"));
  cmd->add_option("--width", a->width, "Input width (default data.width)")
      ->check(roadfuse::cli::whole_number_in(1, 1 << 20, "an input width in pixels"));
  cmd->add_flag("--no-logits", a->no_logits, "Output \"probability\" only");
  cmd->add_option("--sample", a->sample,
                  "Also write a sample input, roadfuse's logits and probabilities for it (.npy) "
                  "and sample.json to this folder");
  roadfuse::cli::add_force_flag(cmd, a->force, "--onnx or --sample");
  cmd->callback([a] {
    using namespace roadfuse;
    if (!fusion::onnx_export_available())
      throw std::runtime_error(
          "export: this roadfuse was built without ONNX support: install libonnx-dev and "
          "libprotobuf-dev (scripts/setup.sh) and rebuild with CMake option ROADFUSE_ONNX=ON");
    const train::ModelSpec spec = cli::selected_models(a->models, "export").front();
    train::LoadedModel loaded = train::load_model(spec, a->models.selection.overrides);
    fusion::FusionModel& model = *loaded.model;
    train::check_output_file(a->onnx, "--onnx", "an ONNX model written by roadfuse export", is_roadfuse_onnx,
                             {loaded.run.data.root}, a->force);
    if (!a->sample.empty()) train::check_output_folder(a->sample, "--sample", "export", {loaded.run.data.root}, a->force);
    fusion::OnnxExportOptions options;
    options.height = a->height > 0 ? a->height : loaded.run.data.height;
    options.width = a->width > 0 ? a->width : loaded.run.data.width;
    options.logits_output = !a->no_logits;
    const std::string inputs = train::inputs_text(model.modalities());
    options.doc = "roadfuse " + model.plan().topology + " fusion of " + inputs + " from " + spec.checkpoint;
    options.metadata = {{"roadfuse.checkpoint", spec.checkpoint},
                        {"roadfuse.topology", model.plan().topology},
                        {"roadfuse.inputs", inputs},
                        {"roadfuse.config", loaded.run.json.dump()}};
    if (!a->sample.empty())  // before anything is written: the input and the forward's full-size maps
      data::check_image_size(options.width, options.height, "export --sample at --width x --height",
                             4.0 * kSampleBatch * (model.input_channels() + 5.0 * model.options().base *
                                                   static_cast<double>(model.plan().streams.size())));
    const std::string bytes = fusion::export_onnx(model, options);
    const std::filesystem::path folder = std::filesystem::path(a->onnx).parent_path();
    std::error_code error;
    if (!folder.empty()) std::filesystem::create_directories(folder, error);
    if (error)
      throw std::runtime_error(a->onnx + ": cannot create its folder " + folder.string() + ": " +
                               error.message());
    nn::write_file_atomic(a->onnx, bytes);
    std::string described;
    for (const auto& in : fusion::onnx_inputs(model))
      described += (described.empty() ? "" : ", ") + in.name + " [batch, " +
                   std::to_string(in.channel_end - in.channel_begin) + ", " +
                   std::to_string(options.height) + ", " + std::to_string(options.width) + "]";
    std::printf("export: wrote %s (%s fusion of %s, opset 13, %.1f KB): inputs %s; outputs %s\n",
                a->onnx.c_str(), model.plan().topology.c_str(), inputs.c_str(), bytes.size() / 1024.0,
                described.c_str(), options.logits_output ? "probability, logits" : "probability");
    if (!a->sample.empty()) {
      write_sample(a->sample, a->onnx, model, options.height, options.width);
      std::printf("export: sample input and roadfuse's outputs in %s/sample.json\n", a->sample.c_str());
      if (model.options().precision != nn::Precision::fp32)
        std::printf("export: the checkpoint runs its convs in %s; the ONNX graph is fp32, and so are the "
                    "sample's outputs (docs/INTEROP.md)\n", nn::precision_name(model.options().precision));
    }
  });
}};

}  // namespace
