#include "fusion/onnx_export.h"

#include <set>
#include <stdexcept>
#include <utility>

#ifdef ROADFUSE_WITH_ONNX
#include <onnx/onnx_pb.h>
#endif

namespace roadfuse::fusion {

std::vector<OnnxInput> onnx_inputs(const FusionModel& model) {
  const FusionPlan& plan = model.plan();
  if (plan.streams.size() == 1) return {{"input", 0, model.input_channels()}};
  std::vector<OnnxInput> inputs;
  for (const auto& sp : plan.streams) inputs.push_back({sp.name, sp.channel_begin, sp.channel_end});
  return inputs;
}

nn::Tensor onnx_graph_forward(FusionModel& model, const nn::Tensor& input) {
  const nn::Precision trained = model.options().precision;
  model.set_precision(nn::Precision::fp32);
  try {
    nn::Tensor logits = model.forward(input);
    model.set_precision(trained);
    return logits;
  } catch (...) {
    model.set_precision(trained);
    throw;
  }
}

#ifndef ROADFUSE_WITH_ONNX

bool onnx_export_available() { return false; }

std::string export_onnx(const FusionModel&, const OnnxExportOptions&) {
  throw std::runtime_error(
      "this roadfuse was built without ONNX support: install libonnx-dev and libprotobuf-dev "
      "(scripts/setup.sh) and rebuild (CMake option ROADFUSE_ONNX)");
}

#else

bool onnx_export_available() { return true; }

namespace {

constexpr int kOpset = 13;
// IR version 7 is the one opset 13 came with (ONNX 1.8): the oldest runtime that knows the
// opset reads the file.
constexpr int kIrVersion = 7;

// The graph under construction: nodes whose one output is named like the node (unless told
// otherwise), and initializers taken from the model's state_dict by name.
class GraphBuilder {
 public:
  GraphBuilder(onnx::GraphProto& graph, std::map<std::string, nn::Tensor> state)
      : graph_(graph), state_(std::move(state)) {}

  onnx::NodeProto& node(const std::string& op, const std::string& name,
                        const std::vector<std::string>& inputs, const std::string& output = {}) {
    if (!names_.insert(name).second) throw std::logic_error("export_onnx: node " + name + " twice");
    onnx::NodeProto& n = *graph_.add_node();
    n.set_op_type(op);
    n.set_name(name);
    for (const auto& i : inputs) n.add_input(i);
    n.add_output(output.empty() ? name : output);
    return n;
  }
  // The node's output name.
  static const std::string& out(const onnx::NodeProto& n) { return n.output(0); }

  bool has(const std::string& key) const { return state_.count(key) != 0; }
  // The state_dict tensor `key` as an initializer (added once).
  std::string weight(const std::string& key) {
    const auto it = state_.find(key);
    if (it == state_.end()) throw std::logic_error("export_onnx: the model has no tensor " + key);
    if (used_.insert(key).second) {
      const nn::Tensor& t = it->second;
      onnx::TensorProto& init = *graph_.add_initializer();
      init.set_name(key);
      init.set_data_type(onnx::TensorProto::FLOAT);
      for (int64_t d : t.shape()) init.add_dims(d);
      // raw_data is little-endian, as is every machine roadfuse builds for.
      init.set_raw_data(reinterpret_cast<const char*>(t.data()),
                        static_cast<std::size_t>(t.numel()) * sizeof(float));
    }
    return key;
  }
  // A constant int64 vector (pads, slice bounds) as an initializer.
  std::string ints(const std::string& name, const std::vector<int64_t>& values) {
    onnx::TensorProto& init = *graph_.add_initializer();
    init.set_name(name);
    init.set_data_type(onnx::TensorProto::INT64);
    init.add_dims(static_cast<int64_t>(values.size()));
    for (int64_t v : values) init.add_int64_data(v);
    return name;
  }
  // Every state_dict tensor went into the graph (num_batches_tracked is training bookkeeping).
  void check_all_used() const {
    for (const auto& [key, tensor] : state_)
      if (!used_.count(key) && !key.ends_with(".num_batches_tracked"))
        throw std::logic_error("export_onnx: the graph does not use " + key);
  }

 private:
  onnx::GraphProto& graph_;
  std::map<std::string, nn::Tensor> state_;
  std::set<std::string> used_;
  std::set<std::string> names_;
};

void set_ints(onnx::NodeProto& n, const std::string& name, const std::vector<int64_t>& values) {
  onnx::AttributeProto& a = *n.add_attribute();
  a.set_name(name);
  a.set_type(onnx::AttributeProto::INTS);
  for (int64_t v : values) a.add_ints(v);
}
void set_int(onnx::NodeProto& n, const std::string& name, int64_t value) {
  onnx::AttributeProto& a = *n.add_attribute();
  a.set_name(name);
  a.set_type(onnx::AttributeProto::INT);
  a.set_i(value);
}
void set_float(onnx::NodeProto& n, const std::string& name, float value) {
  onnx::AttributeProto& a = *n.add_attribute();
  a.set_name(name);
  a.set_type(onnx::AttributeProto::FLOAT);
  a.set_f(value);
}
void set_string(onnx::NodeProto& n, const std::string& name, const std::string& value) {
  onnx::AttributeProto& a = *n.add_attribute();
  a.set_name(name);
  a.set_type(onnx::AttributeProto::STRING);
  a.set_s(value);
}

// A float tensor [batch, channels, height, width] as a graph input or output.
void add_value_info(onnx::ValueInfoProto& v, const std::string& name, int64_t channels,
                    int64_t height, int64_t width) {
  v.set_name(name);
  onnx::TypeProto_Tensor& t = *v.mutable_type()->mutable_tensor_type();
  t.set_elem_type(onnx::TensorProto::FLOAT);
  onnx::TensorShapeProto& shape = *t.mutable_shape();
  shape.add_dim()->set_dim_param("batch");
  for (int64_t d : {channels, height, width}) shape.add_dim()->set_dim_value(d);
}

// The layers of FusionModel::run (fusion/model.cpp) as nodes, one function per module kind.
class ModelGraph {
 public:
  ModelGraph(GraphBuilder& g, const FusionModel& model, float bn_eps)
      : g_(g), model_(model), bn_eps_(bn_eps) {}

  // `path`.conv (Conv2d, bias where the module has one), a kxk kernel with "same" padding.
  std::string conv(const std::string& path, const std::string& x, int64_t kernel,
                   const std::string& output = {}) {
    const std::string weights = model_.weights_of(path);
    std::vector<std::string> inputs = {x, g_.weight(weights + ".weight")};
    if (g_.has(weights + ".bias")) inputs.push_back(g_.weight(weights + ".bias"));
    onnx::NodeProto& n = g_.node("Conv", path, inputs, output);
    const int64_t pad = kernel / 2;
    set_ints(n, "kernel_shape", {kernel, kernel});
    set_ints(n, "pads", {pad, pad, pad, pad});
    set_ints(n, "strides", {1, 1});
    return GraphBuilder::out(n);
  }
  std::string unary(const std::string& op, const std::string& name, const std::string& x) {
    return GraphBuilder::out(g_.node(op, name, {x}));
  }
  std::string binary(const std::string& op, const std::string& name, const std::string& a,
                     const std::string& b) {
    return GraphBuilder::out(g_.node(op, name, {a, b}));
  }
  std::string concat(const std::string& name, const std::vector<std::string>& xs) {
    onnx::NodeProto& n = g_.node("Concat", name, xs);
    set_int(n, "axis", 1);
    return GraphBuilder::out(n);
  }
  std::string slice(const std::string& name, const std::string& x, const std::vector<int64_t>& starts,
                    const std::vector<int64_t>& ends, const std::vector<int64_t>& axes,
                    const std::string& output = {}) {
    onnx::NodeProto& n = g_.node("Slice", name,
                                 {x, g_.ints(name + ".starts", starts), g_.ints(name + ".ends", ends),
                                  g_.ints(name + ".axes", axes)},
                                 output);
    return GraphBuilder::out(n);
  }

  // conv -> [bn] -> relu (fusion/unet.cpp conv_bn_relu); `which` is "1" or "2".
  std::string conv_bn_relu(const std::string& block, const std::string& which, const std::string& x) {
    std::string h = conv(block + ".conv" + which, x, 3);
    const std::string bn = block + ".bn" + which, w = model_.weights_of(bn);
    if (g_.has(w + ".weight")) {
      onnx::NodeProto& n = g_.node("BatchNormalization", bn,
                                   {h, g_.weight(w + ".weight"), g_.weight(w + ".bias"),
                                    g_.weight(w + ".running_mean"), g_.weight(w + ".running_var")});
      set_float(n, "epsilon", bn_eps_);
      h = GraphBuilder::out(n);
    }
    return unary("Relu", block + ".relu" + which, h);
  }
  // ConvBlock::forward.
  std::string block(const std::string& path, const std::string& x) {
    return conv_bn_relu(path, "2", conv_bn_relu(path, "1", x));
  }
  // A decoder block (decode_block after ConvBlock::upsample): up, concat [up, skip], convs.
  std::string decoder_block(const std::string& path, const std::string& below, const std::string& skip) {
    const std::string w = model_.weights_of(path + ".up");
    onnx::NodeProto& up = g_.node("ConvTranspose", path + ".up",
                                  {below, g_.weight(w + ".weight"), g_.weight(w + ".bias")});
    set_ints(up, "kernel_shape", {2, 2});
    set_ints(up, "strides", {2, 2});
    return block(path, concat(path + ".concat", {GraphBuilder::out(up), skip}));
  }

  struct Encoded {
    std::vector<std::string> skips;
    std::string bottleneck;
  };
  // UNetStream::encode (no dropout: inference).
  Encoded encode(const std::string& stream, const std::string& x) {
    Encoded e;
    std::string h = x;
    for (int level = 0; level < model_.depth(); ++level) {
      const std::string path = stream + ".enc." + std::to_string(level);
      h = block(path, h);
      e.skips.push_back(h);
      onnx::NodeProto& pool = g_.node("MaxPool", path + ".pool", {h});
      set_ints(pool, "kernel_shape", {2, 2});
      set_ints(pool, "strides", {2, 2});
      h = GraphBuilder::out(pool);
    }
    e.bottleneck = block(stream + ".bottleneck", h);
    return e;
  }

  // AttentionFusion::forward at `path` ("attention.enc.0") over the streams' maps.
  std::string attention_fusion(const std::string& path, const std::vector<std::string>& maps) {
    const FusionPlan& plan = model_.plan();
    const AttentionOptions& options = model_.options().attention;
    std::vector<std::string> attended, logits;
    for (std::size_t s = 0; s < maps.size(); ++s) {
      const std::string at = path + "." + plan.streams[s].name;
      std::string a = maps[s];
      if (options.channel) {
        const std::string ch = at + ".channel";
        std::string pooled = unary("GlobalAveragePool", ch + ".pool", a);
        std::string hidden = unary("Relu", ch + ".relu", conv(ch + ".fc1", pooled, 1));
        std::string gate = unary("Sigmoid", ch + ".sigmoid", conv(ch + ".fc2", hidden, 1));
        a = binary("Mul", ch + ".scale", a, gate);
      }
      if (options.spatial) logits.push_back(conv(at + ".spatial", a, 1));
      attended.push_back(a);
    }
    std::string sum;
    if (!logits.empty()) {
      onnx::NodeProto& softmax = g_.node("Softmax", path + ".weights", {concat(path + ".logits", logits)});
      set_int(softmax, "axis", 1);
      const std::string weights = GraphBuilder::out(softmax);
      for (std::size_t s = 0; s < attended.size(); ++s) {
        const std::string at = path + "." + plan.streams[s].name;
        const auto c = static_cast<int64_t>(s);
        std::string w = slice(at + ".weight", weights, {c}, {c + 1}, {1});
        std::string weighted = binary("Mul", at + ".weighted", attended[s], w);
        sum = s == 0 ? weighted : binary("Add", path + ".sum." + std::to_string(s), sum, weighted);
      }
    } else {
      for (std::size_t s = 0; s < attended.size(); ++s)
        sum = s == 0 ? attended[s]
                     : binary("Add", path + ".sum." + std::to_string(s), sum, attended[s]);
    }
    return sum;
  }

  // FusionModel::run from the padded stream inputs to the head's logits (at the padded size),
  // the value `head_output`.
  std::string streams_and_head(const std::vector<std::string>& stream_inputs,
                               const std::string& head_output) {
    const FusionPlan& plan = model_.plan();
    const std::size_t n = plan.streams.size();
    const int depth = model_.depth();
    std::vector<Encoded> encoded;
    for (std::size_t s = 0; s < n; ++s)
      encoded.push_back(encode("streams." + plan.streams[s].name, stream_inputs[s]));
    std::vector<std::string> last_maps;
    if (model_.attention()) {
      std::vector<std::string> fused_skips;
      for (int level = 0; level < depth; ++level) {
        std::vector<std::string> maps;
        for (const auto& e : encoded) maps.push_back(e.skips[level]);
        fused_skips.push_back(attention_fusion("attention.enc." + std::to_string(level), maps));
      }
      std::vector<std::string> bottlenecks;
      for (const auto& e : encoded) bottlenecks.push_back(e.bottleneck);
      std::string h = attention_fusion("attention.bottleneck", bottlenecks);
      for (int block_index = 0; block_index < depth; ++block_index)
        h = decoder_block("dec." + std::to_string(block_index), h, fused_skips[depth - 1 - block_index]);
      last_maps.push_back(h);
    } else {
      for (std::size_t s = 0; s < n; ++s) {
        const StreamPlan& sp = plan.streams[s];
        const std::string stream = "streams." + sp.name;
        std::string h = encoded[s].bottleneck;
        for (int block_index = 0; block_index < depth; ++block_index) {
          const int level = depth - 1 - block_index;
          const std::string path = stream + ".dec." + std::to_string(block_index);
          std::string skip = encoded[sp.skip_source].skips[level];
          if (plan.skip_merge == SkipMerge::Add)
            skip = binary("Add", path + ".skip_add", encoded[s].skips[level], skip);
          h = decoder_block(path, h, skip);
        }
        last_maps.push_back(h);
      }
    }
    const std::string fused = last_maps.size() == 1 ? last_maps.front() : concat("fuse", last_maps);
    return conv("head", fused, 1, head_output);
  }

 private:
  GraphBuilder& g_;
  const FusionModel& model_;
  float bn_eps_;
};

const char* onnx_pad_mode(nn::PadMode mode) {
  switch (mode) {
    case nn::PadMode::Zeros: return "constant";
    case nn::PadMode::Replicate: return "edge";
    case nn::PadMode::Reflect: return "reflect";
  }
  throw std::logic_error("export_onnx: unknown padding mode");
}

// Every BatchNorm2d of a FusionModel is built with nn::BatchNorm2d's default eps (PyTorch's
// 1e-5); the first stream's first one stands for all (the shared decoder of attention fusion
// has no accessor of its own).
float batch_norm_eps(const FusionModel& model) {
  const ConvBlock& first = model.streams().front()->encoder()[0];
  return first.bn1 ? first.bn1->eps : 1e-5f;
}

}  // namespace

std::string export_onnx(const FusionModel& model, const OnnxExportOptions& options) {
  const int64_t height = options.height, width = options.width;
  if (height <= 0 || width <= 0)
    throw std::runtime_error("export_onnx: the input size must be positive, got " +
                             std::to_string(height) + "x" + std::to_string(width));
  const auto [padded_h, padded_w] = model.padded_size(height, width);
  const bool padded = padded_h != height || padded_w != width;
  if (model.padding() == nn::PadMode::Reflect && (padded_h - height >= height || padded_w - width >= width))
    throw std::runtime_error("model.padding: \"reflect\" pads " + std::to_string(height) + "x" +
                             std::to_string(width) + " to " + std::to_string(padded_h) + "x" +
                             std::to_string(padded_w) +
                             ", more than the input has to reflect; export a larger --height/--width");

  onnx::ModelProto proto;
  proto.set_ir_version(kIrVersion);
  proto.set_producer_name("roadfuse");
  proto.set_model_version(1);
  if (!options.doc.empty()) proto.set_doc_string(options.doc);
  onnx::OperatorSetIdProto& opset = *proto.add_opset_import();
  opset.set_domain("");
  opset.set_version(kOpset);
  for (const auto& [key, value] : options.metadata) {
    onnx::StringStringEntryProto& entry = *proto.add_metadata_props();
    entry.set_key(key);
    entry.set_value(value);
  }
  onnx::GraphProto& graph = *proto.mutable_graph();
  graph.set_name(model.plan().topology + "_fusion");

  GraphBuilder g(graph, model.state_dict());
  ModelGraph net(g, model, batch_norm_eps(model));
  std::vector<std::string> stream_inputs;
  const std::vector<OnnxInput> inputs = onnx_inputs(model);
  for (const auto& input : inputs) {
    add_value_info(*graph.add_input(), input.name, input.channel_end - input.channel_begin, height, width);
    if (!padded) {
      stream_inputs.push_back(input.name);
      continue;
    }
    // Bottom/right only, as nn::pad2d(x, 0, ph, 0, pw); the streams' slices of one padded input
    // are the padded slices, so each input pads on its own.
    const std::string name = inputs.size() == 1 ? "pad" : "pad." + input.name;
    onnx::NodeProto& pad = g.node(
        "Pad", name,
        {input.name, g.ints(name + ".pads", {0, 0, 0, 0, 0, 0, padded_h - height, padded_w - width})});
    set_string(pad, "mode", onnx_pad_mode(model.padding()));
    stream_inputs.push_back(GraphBuilder::out(pad));
  }
  // Unpadded, the head's output is the logits; else the crop's.
  std::string logits = net.streams_and_head(stream_inputs, padded ? "head" : "logits");
  if (padded) logits = net.slice("crop", logits, {0, 0}, {height, width}, {2, 3}, "logits");
  net.unary("Sigmoid", "probability", logits);
  g.check_all_used();

  add_value_info(*graph.add_output(), "probability", 1, height, width);
  if (options.logits_output) add_value_info(*graph.add_output(), "logits", 1, height, width);

  std::string bytes;
  if (!proto.SerializeToString(&bytes)) throw std::runtime_error("export_onnx: serialization failed");
  return bytes;
}

#endif  // ROADFUSE_WITH_ONNX

}  // namespace roadfuse::fusion
