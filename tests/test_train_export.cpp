// `roadfuse export --onnx` (fusion/onnx_export.h): small models of every topology, exported,
// parsed back and checked by ONNX's own checker and shape inference; their inputs, outputs,
// node counts, initializers and the inferred output shape. Plus the bad input: a stored config
// that cannot be rebuilt, an unwritable output, a size reflect padding cannot pad, and a build
// without ONNX. (scripts/check_onnx.sh compares the numbers with ONNX Runtime.)
#include <catch2/catch.hpp>

#include "tests/run_roadfuse.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "data/npy.h"
#include "fusion/onnx_export.h"
#include "nn/atomic_file.h"
#include "nn/autograd.h"
#include "nn/precision.h"
#include "train/apply/models.h"
#include "train/core/checkpoint_io.h"
#include "train/core/config.h"
#include "tests/test_helpers.h"

#ifdef ROADFUSE_WITH_ONNX
#include <onnx/checker.h>
#include <onnx/defs/schema.h>
#include <onnx/onnx_pb.h>
#include <onnx/shape_inference/implementation.h>
#endif

using namespace roadfuse;
namespace fs = std::filesystem;

namespace {

using roadfuse::testing::Output;
using roadfuse::testing::run_roadfuse;

using roadfuse::test::ScratchDir;

// A small model's checkpoint (depth 2, base 2) written by the trainer's own save.
std::string make_checkpoint(const fs::path& dir, const std::string& name,
                            std::vector<std::string> overrides) {
  overrides.insert(overrides.begin(), {"model.depth=2", "model.base=2", "data.height=13", "data.width=21"});
  const train::RunConfig config =
      train::load_run_config(ROADFUSE_SOURCE_DIR "/configs/base.json", overrides);
  fusion::FusionModel model(config.model);
  const std::string path = (dir / (name + ".safetensors")).string();
  train::save_run_checkpoint(path, model, nullptr, config.json, train::RunState{});
  return path;
}

struct Case {
  std::string name, topology, inputs, routing;
  bool shared = false;  // model.share_weights
};

}  // namespace

#ifdef ROADFUSE_WITH_ONNX

namespace {

std::map<std::string, int> op_counts(const onnx::GraphProto& graph) {
  std::map<std::string, int> counts;
  for (const auto& node : graph.node()) ++counts[node.op_type()];
  return counts;
}

// [batch, C, H, W] as text ("batch,4,13,21"), from a value's type.
std::string shape_text(const onnx::ValueInfoProto& v) {
  std::string text;
  for (const auto& d : v.type().tensor_type().shape().dim())
    text += (text.empty() ? "" : ",") + (d.has_dim_param() ? d.dim_param() : std::to_string(d.dim_value()));
  return text;
}

const onnx::NodeProto* find_node(const onnx::GraphProto& graph, const std::string& name) {
  for (const auto& node : graph.node())
    if (node.name() == name) return &node;
  return nullptr;
}

// Parses the bytes, runs the checker and strict shape inference with the outputs' shapes
// cleared, so that the output shapes checked afterwards are the inferred ones.
onnx::ModelProto parse_checked(const std::string& bytes) {
  onnx::ModelProto proto;
  REQUIRE(proto.ParseFromString(bytes));
  REQUIRE_NOTHROW(onnx::checker::check_model(proto));
  for (auto& output : *proto.mutable_graph()->mutable_output())
    output.mutable_type()->mutable_tensor_type()->clear_shape();
  REQUIRE_NOTHROW(onnx::shape_inference::InferShapes(
      proto, onnx::OpSchemaRegistry::Instance(), onnx::ShapeInferenceOptions(true, 1, false)));
  return proto;
}

}  // namespace

TEST_CASE("export: every topology as an ONNX graph with the model's layers, weights and shapes",
          "[train][export]") {
  ScratchDir dir("export_topologies");
  const Case c = GENERATE(Case{"single", "single", R"(["rgb"])", ""},
                          Case{"early", "early", R"(["rgb","adi"])", ""},
                          Case{"late", "late", R"(["rgb","adi"])", ""},
                          Case{"cross", "cross", R"(["rgb","adi"])", ""},
                          Case{"cross_add", "cross_add", R"(["rgb","adi"])", ""},
                          Case{"cross3", "cross", R"(["rgb","adi","alt"])", "[2,0,1]"},
                          Case{"attention", "attention", R"(["rgb","adi"])", ""},
                          Case{"cross_add_siamese", "cross_add", R"(["rgb","adi"])", "", true},
                          Case{"late_siamese", "late", R"(["adi","alt"])", "", true},
                          Case{"attention_siamese", "attention", R"(["rgb","adi"])", "", true});
  const bool batch_norm = GENERATE(false, true);
  // 13x21 pads to 16x24 at depth 2; 16x24 needs no padding.
  const bool padded = GENERATE(true, false);
  const int64_t height = padded ? 13 : 16, width = padded ? 21 : 24;
  INFO(c.name << (batch_norm ? " with batch norm" : "") << ", " << height << "x" << width);
  std::vector<std::string> overrides = {"model.topology=" + c.topology, "data.inputs=" + c.inputs,
                                        std::string("model.batch_norm=") + (batch_norm ? "true" : "false")};
  if (!c.routing.empty()) overrides.push_back("model.skip_routing=" + c.routing);
  if (c.shared) overrides.push_back("model.share_weights=true");
  const std::string path = make_checkpoint(dir.path, c.name, overrides);

  train::LoadedModel loaded = train::load_model({"", path});
  const fusion::FusionModel& model = *loaded.model;
  fusion::OnnxExportOptions options;
  options.height = height;
  options.width = width;
  const onnx::ModelProto proto = parse_checked(fusion::export_onnx(model, options));
  const onnx::GraphProto& graph = proto.graph();
  REQUIRE(proto.opset_import_size() == 1);
  CHECK(proto.opset_import(0).version() == 13);

  // Inputs: one "input" for single/early, one per stream otherwise, each with its channels.
  const int streams = static_cast<int>(model.plan().streams.size());
  const bool multi = c.topology != "single" && c.topology != "early";
  std::vector<std::string> expected_inputs;
  if (!multi) {
    expected_inputs.push_back("input:batch," + std::to_string(model.input_channels()) + "," +
                              std::to_string(height) + "," + std::to_string(width));
  } else {
    for (const auto& sp : model.plan().streams)
      expected_inputs.push_back(sp.name + ":batch," + std::to_string(sp.channel_end - sp.channel_begin) +
                                "," + std::to_string(height) + "," + std::to_string(width));
  }
  std::vector<std::string> inputs;
  for (const auto& in : graph.input()) inputs.push_back(in.name() + ":" + shape_text(in));
  CHECK(inputs == expected_inputs);

  // Outputs with their inferred shapes.
  const std::string out_shape = "batch,1," + std::to_string(height) + "," + std::to_string(width);
  REQUIRE(graph.output_size() == 2);
  CHECK(graph.output(0).name() == "probability");
  CHECK(graph.output(1).name() == "logits");
  CHECK(shape_text(graph.output(0)) == out_shape);
  CHECK(shape_text(graph.output(1)) == out_shape);
  CHECK(graph.output(0).type().tensor_type().elem_type() == onnx::TensorProto::FLOAT);

  // Node counts from the architecture (fusion/unet.h, fusion/attention.h).
  const int d = model.depth();
  const bool attention = c.topology == "attention";
  const int level_gates = attention ? (d + 1) * streams : 0;  // gates per stream and level
  const int convs3 = attention ? streams * (2 * d + 2) + 2 * d : streams * (4 * d + 2);
  const int decoder_blocks = attention ? d : streams * d;
  std::map<std::string, int> expected = {
      {"Conv", convs3 + 1 + (attention ? level_gates * 3 : 0)},
      {"Relu", convs3 + level_gates},
      {"MaxPool", streams * d},
      {"ConvTranspose", decoder_blocks},
      {"Concat", decoder_blocks + (attention ? d + 1 : streams > 1 ? 1 : 0)},
      {"Sigmoid", 1 + level_gates},
  };
  if (batch_norm) expected["BatchNormalization"] = convs3;
  if (padded) {
    expected["Pad"] = static_cast<int>(expected_inputs.size());
    expected["Slice"] = 1;
  }
  if (c.topology == "cross_add") expected["Add"] = streams * d;
  if (attention) {
    expected["GlobalAveragePool"] = level_gates;
    expected["Mul"] = 2 * level_gates;
    expected["Softmax"] = d + 1;
    expected["Slice"] += level_gates;
    expected["Add"] = (d + 1) * (streams - 1);
  }
  CHECK(op_counts(graph) == expected);

  // Every Conv runs one of the model's Conv2d, and every Conv2d runs: the weights Conv nodes
  // read are the rank-4 tensors but "up". Unshared, each in one node; with shared weights each
  // shared one in one node per stream ("shared.enc.1.conv1.weight" in streams.rgb.enc.1.conv1
  // and streams.adi.enc.1.conv1), a stem in its stream's enc.0.conv1.
  const auto state = model.state_dict();
  std::map<std::string, int> conv_weights, uses;
  for (const auto& [key, tensor] : state)
    if (tensor.rank() == 4 && !key.ends_with(".up.weight")) conv_weights[key] = 0;
  for (const auto& node : graph.node())
    if (node.op_type() == "Conv") ++uses[node.input(1)];
  for (auto& [key, n] : conv_weights) n = uses.count(key) ? uses.at(key) : 0;
  CHECK(uses.size() == conv_weights.size());
  for (const auto& [key, n] : conv_weights) {
    INFO(key);
    CHECK(n == (key.rfind("shared.", 0) == 0 ? streams : 1));
  }
  if (c.shared) {
    CHECK(model.plan().shared);
    const std::string first = model.plan().streams[0].name, second = model.plan().streams[1].name;
    for (const std::string layer : {".enc.1.conv2", ".bottleneck.conv1"}) {
      const onnx::NodeProto* a = find_node(graph, "streams." + first + layer);
      const onnx::NodeProto* b = find_node(graph, "streams." + second + layer);
      REQUIRE(a != nullptr);
      REQUIRE(b != nullptr);
      CHECK(a->input(1) == "shared" + layer + ".weight");
      CHECK(b->input(1) == a->input(1));
    }
    const onnx::NodeProto* stem = find_node(graph, "streams." + second + ".enc.0.conv1");
    REQUIRE(stem != nullptr);
    CHECK(stem->input(1) == (model.plan().stems ? "streams." + second + ".stem.weight"
                                                : std::string("shared.enc.0.conv1.weight")));
    if (!attention) {
      const onnx::NodeProto* up = find_node(graph, "streams." + second + ".dec.0.up");
      REQUIRE(up != nullptr);
      CHECK(up->input(1) == "shared.dec.0.up.weight");
    }
    if (batch_norm) {
      // Each stream's BatchNormalization reads its own stream's tensors (per-stream batch norm).
      for (const std::string& stream : {first, second}) {
        INFO(stream);
        const onnx::NodeProto* bn = find_node(graph, "streams." + stream + ".enc.0.bn2");
        REQUIRE(bn != nullptr);
        CHECK(bn->input(1) == "streams." + stream + ".enc.0.bn2.weight");
        CHECK(bn->input(3) == "streams." + stream + ".enc.0.bn2.running_mean");
        const onnx::NodeProto* deep = find_node(graph, "streams." + stream + ".bottleneck.bn1");
        REQUIRE(deep != nullptr);
        CHECK(deep->input(4) == "streams." + stream + ".bottleneck.bn1.running_var");
      }
      if (!attention) {
        const onnx::NodeProto* dec = find_node(graph, "streams." + second + ".dec.1.bn1");
        REQUIRE(dec != nullptr);
        CHECK(dec->input(2) == "streams." + second + ".dec.1.bn1.bias");
      }
    }
  }

  // The initializers are the state_dict under its names, bit for bit (bar num_batches_tracked),
  // plus the int64 constants of Pad and Slice.
  int weights = 0;
  for (const auto& init : graph.initializer()) {
    if (init.data_type() == onnx::TensorProto::INT64) continue;
    ++weights;
    INFO(init.name());
    const auto it = state.find(init.name());
    REQUIRE(it != state.end());
    CHECK(std::vector<int64_t>(init.dims().begin(), init.dims().end()) == it->second.shape());
    REQUIRE(init.raw_data().size() == static_cast<std::size_t>(it->second.numel()) * sizeof(float));
    CHECK(std::memcmp(init.raw_data().data(), it->second.data(), init.raw_data().size()) == 0);
  }
  int expected_weights = 0;
  for (const auto& [key, tensor] : state) expected_weights += !key.ends_with(".num_batches_tracked");
  CHECK(weights == expected_weights);

  // Routing: cross decoders concatenate the routed stream's skip (the last block: level 0).
  if (c.topology == "cross" || c.topology == "cross_add") {
    for (const auto& sp : model.plan().streams) {
      const std::string block = "streams." + sp.name + ".dec." + std::to_string(d - 1);
      const onnx::NodeProto* concat = find_node(graph, block + ".concat");
      REQUIRE(concat != nullptr);
      REQUIRE(concat->input_size() == 2);
      CHECK(concat->input(0) == block + ".up");
      const std::string routed = "streams." + model.plan().streams[sp.skip_source].name + ".enc.0.relu2";
      if (c.topology == "cross") {
        CHECK(concat->input(1) == routed);
      } else {
        const onnx::NodeProto* add = find_node(graph, block + ".skip_add");
        REQUIRE(add != nullptr);
        CHECK(concat->input(1) == block + ".skip_add");
        CHECK(add->input(0) == "streams." + sp.name + ".enc.0.relu2");
        CHECK(add->input(1) == routed);
      }
    }
  }
  if (batch_norm) {
    const onnx::NodeProto* bn = find_node(graph, "streams." + model.plan().streams[0].name + ".enc.0.bn1");
    REQUIRE(bn != nullptr);
    REQUIRE(bn->attribute_size() == 1);
    CHECK(bn->attribute(0).name() == "epsilon");
    CHECK(bn->attribute(0).f() == Approx(1e-5f));
  }
}

TEST_CASE("export: the padding mode becomes Pad's mode, and --no-logits drops the output",
          "[train][export]") {
  ScratchDir dir("export_padding");
  const auto [padding, mode] = GENERATE(std::pair{"zeros", "constant"}, std::pair{"replicate", "edge"},
                                        std::pair{"reflect", "reflect"});
  const std::string path = make_checkpoint(dir.path, padding, {std::string("model.padding=") + padding});
  train::LoadedModel loaded = train::load_model({"", path});
  fusion::OnnxExportOptions options;
  options.height = 13;
  options.width = 21;
  options.logits_output = false;
  const onnx::ModelProto proto = parse_checked(fusion::export_onnx(*loaded.model, options));
  const onnx::NodeProto* pad = find_node(proto.graph(), "pad");
  REQUIRE(pad != nullptr);
  REQUIRE(pad->attribute_size() == 1);
  CHECK(pad->attribute(0).s() == mode);
  REQUIRE(proto.graph().output_size() == 1);
  CHECK(proto.graph().output(0).name() == "probability");
  CHECK(shape_text(proto.graph().output(0)) == "batch,1,13,21");
}

TEST_CASE("export: the command writes the model and a sample, and refuses bad input",
          "[train][export][cli]") {
  ScratchDir dir("export_cli");
  const std::string path = make_checkpoint(dir.path, "late", {"model.topology=late", R"(data.inputs=["rgb","adi"])",
                                                              "model.batch_norm=true"});
  const std::string onnx_path = (dir.path / "model.onnx").string();
  const std::string sample = (dir.path / "sample").string();
  const Output ok = run_roadfuse("export '" + path + "' --onnx '" + onnx_path + "' --sample '" + sample +
                                 "' --height 9 --width 11");
  INFO(ok.text);
  REQUIRE(ok.status == 0);
  CHECK_THAT(ok.text, Catch::Contains("rgb [batch, 3, 9, 11], adi [batch, 1, 9, 11]"));
  onnx::ModelProto proto = parse_checked(nn::read_file(onnx_path));
  CHECK(shape_text(proto.graph().output(0)) == "batch,1,9,11");
  for (const char* file : {"rgb.npy", "adi.npy", "logits.npy", "probability.npy", "sample.json"})
    CHECK(fs::exists(fs::path(sample) / file));
  // The sample's arrays: NumPy headers with the full shape, float32 data after them.
  const std::string rgb = nn::read_file(sample + "/rgb.npy");
  CHECK_THAT(rgb, Catch::Contains("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3, 9, 11), }"));
  CHECK(rgb.size() % 64 == (2 * 3 * 9 * 11 * 4) % 64);
  CHECK_THAT(nn::read_file(sample + "/probability.npy"), Catch::Contains("'shape': (2, 1, 9, 11)"));
  CHECK_THAT(nn::read_file(sample + "/sample.json"), Catch::Contains("\"name\": \"adi\""));
  bool has_config = false;
  for (const auto& entry : proto.metadata_props()) has_config |= entry.key() == "roadfuse.config";
  CHECK(has_config);

  SECTION("an unwritable output is named, and nothing is written") {
    const std::string blocked = (dir.path / "blocked").string();
    nn::write_file_atomic(blocked, "a file where a folder should be");
    const Output out = run_roadfuse("export '" + path + "' --onnx '" + blocked + "/model.onnx'");
    INFO(out.text);
    CHECK(out.status != 0);
    CHECK_THAT(out.text, Catch::Contains(blocked + "/model.onnx"));
  }
  SECTION("a stored config that cannot be rebuilt names the field") {
    train::RunConfig config = train::load_run_config(ROADFUSE_SOURCE_DIR "/configs/base.json",
                                                     {"model.depth=2", "model.base=2"});
    fusion::FusionModel model(config.model);
    nlohmann::json bad = config.json;
    bad["model"]["topology"] = "spiral";
    const std::string bad_path = (dir.path / "bad.safetensors").string();
    train::save_run_checkpoint(bad_path, model, nullptr, bad, train::RunState{});
    CHECK_THROWS_WITH(train::load_model({"", bad_path}),
                      Catch::Contains(bad_path) && Catch::Contains("model.topology"));
    const Output out = run_roadfuse("export '" + bad_path + "' --onnx '" + onnx_path + ".bad'");
    INFO(out.text);
    CHECK(out.status != 0);
    CHECK_THAT(out.text, Catch::Contains("model.topology") && Catch::Contains("spiral"));
    CHECK_FALSE(fs::exists(onnx_path + ".bad"));
  }
  SECTION("a sample too large to compute is refused up front, naming the size and the memory") {
    const Output out = run_roadfuse("export '" + path + "' --onnx '" + onnx_path + ".huge' --sample '" +
                                    sample + ".huge' --height 20000 --width 20000");
    INFO(out.text);
    CHECK(out.status != 0);
    CHECK_THAT(out.text, Catch::Contains("export --sample") && Catch::Contains("20000 x 20000") &&
                             Catch::Contains("GB"));
    CHECK_THAT(out.text, !Catch::Contains("bad_alloc"));
    CHECK_FALSE(fs::exists(onnx_path + ".huge"));
    CHECK_FALSE(fs::exists(sample + ".huge"));
  }
  SECTION("a missing checkpoint is named") {
    const Output out = run_roadfuse("export '" + (dir.path / "none.safetensors").string() + "' --onnx '" +
                                    onnx_path + ".none'");
    CHECK(out.status != 0);
    CHECK_THAT(out.text, Catch::Contains("none.safetensors"));
  }
  SECTION("reflect padding wider than the input is refused") {
    const std::string reflect = make_checkpoint(dir.path, "reflect", {"model.padding=reflect"});
    const Output out = run_roadfuse("export '" + reflect + "' --onnx '" + onnx_path + ".r' --height 2 --width 21");
    INFO(out.text);
    CHECK(out.status != 0);
    CHECK_THAT(out.text, Catch::Contains("model.padding") && Catch::Contains("--height"));
    CHECK_FALSE(fs::exists(onnx_path + ".r"));
  }
}

// The float32 values of a .npy file written by data::write_npy (v1.0 header).
std::vector<float> npy_values(const std::string& path) {
  const std::string bytes = nn::read_file(path);
  REQUIRE(bytes.size() > 10);
  const std::size_t header = 10 + (static_cast<unsigned char>(bytes[8]) | static_cast<unsigned char>(bytes[9]) << 8);
  std::vector<float> values((bytes.size() - header) / 4);
  std::memcpy(values.data(), bytes.data() + header, values.size() * 4);
  return values;
}

TEST_CASE("export: the sample of a bf16 checkpoint is the fp32 forward the graph computes",
          "[train][export][cli][bf16]") {
  if (!nn::bf16_supported()) {
    WARN("no bf16 kernels here (" << nn::bf16_unsupported_reason() << "): nothing to compare");
    return;
  }
  ScratchDir dir("export_bf16");
  const std::string path = make_checkpoint(dir.path, "bf16", {"train.precision=bf16", "model.base=8"});
  const std::string sample = (dir.path / "sample").string();
  const Output out = run_roadfuse("export '" + path + "' --onnx '" + (dir.path / "m.onnx").string() +
                                  "' --sample '" + sample + "'");
  INFO(out.text);
  REQUIRE(out.status == 0);
  CHECK_THAT(out.text, Catch::Contains("bf16") && Catch::Contains("fp32"));
  const std::vector<float> input = npy_values(sample + "/input.npy");
  const std::vector<float> written = npy_values(sample + "/logits.npy");
  train::LoadedModel loaded = train::load_model({"", path});
  REQUIRE(loaded.model->options().precision == nn::Precision::bf16);
  loaded.model->eval();
  const nn::Tensor x = nn::Tensor::from_vector({2, 3, 13, 21}, input);
  nn::NoGradGuard no_grad;
  const nn::Tensor bf16 = loaded.model->forward(x);
  const nn::Tensor fp32 = fusion::onnx_graph_forward(*loaded.model, x);
  REQUIRE(loaded.model->options().precision == nn::Precision::bf16);  // restored
  loaded.model->set_precision(nn::Precision::fp32);
  const nn::Tensor plain = loaded.model->forward(x);
  REQUIRE(written.size() == static_cast<std::size_t>(fp32.numel()));
  double to_fp32 = 0, to_bf16 = 0, graph_vs_plain = 0;
  for (std::size_t i = 0; i < written.size(); ++i) {
    to_fp32 = std::max(to_fp32, std::abs(double(written[i]) - fp32.data()[i]));
    to_bf16 = std::max(to_bf16, std::abs(double(written[i]) - bf16.data()[i]));
    graph_vs_plain = std::max(graph_vs_plain, std::abs(double(plain.data()[i]) - fp32.data()[i]));
  }
  INFO("sample - fp32 forward: " << to_fp32 << ", sample - bf16 forward: " << to_bf16);
  CHECK(graph_vs_plain == 0);
  CHECK(to_fp32 < 1e-6);
  CHECK(to_bf16 > 1e-5);  // the two forwards differ, so the comparison above means something
}

#endif

TEST_CASE("export: write_npy of a shape writes what NumPy and read_npy read", "[train][export]") {
  ScratchDir dir("export_npy");
  const std::vector<float> values = {1.5f, -2, 3, 4, 5, 6.25f};
  const std::string matrix = (dir.path / "m.npy").string();
  data::write_npy(matrix, {2, 3}, values.data());
  const cv::Mat m = data::read_npy(matrix);
  REQUIRE(m.rows == 2);
  REQUIRE(m.cols == 3);
  CHECK(m.at<float>(1, 2) == 6.25f);
  // The same bytes as the matrix writer's.
  const std::string from_shape = nn::read_file(matrix);
  data::write_npy(matrix, cv::Mat(2, 3, CV_32F, const_cast<float*>(values.data())));
  CHECK(nn::read_file(matrix) == from_shape);
  const std::string vector = (dir.path / "v.npy").string();
  data::write_npy(vector, {6}, values.data());
  CHECK_THAT(nn::read_file(vector), Catch::Contains("'shape': (6,), }"));
}

#ifndef ROADFUSE_WITH_ONNX

TEST_CASE("export: a build without ONNX says so", "[train][export][cli]") {
  ScratchDir dir("export_without_onnx");
  const std::string path = make_checkpoint(dir.path, "single", {});
  train::LoadedModel loaded = train::load_model({"", path});
  CHECK_FALSE(fusion::onnx_export_available());
  fusion::OnnxExportOptions options;
  options.height = 13;
  options.width = 21;
  CHECK_THROWS_WITH(fusion::export_onnx(*loaded.model, options), Catch::Contains("without ONNX support"));
  const Output out = run_roadfuse("export '" + path + "' --onnx '" + (dir.path / "m.onnx").string() + "'");
  CHECK(out.status != 0);
  CHECK_THAT(out.text, Catch::Contains("without ONNX support"));
  CHECK_FALSE(fs::exists(dir.path / "m.onnx"));
}

#endif
