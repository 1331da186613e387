#pragma once
// A FusionModel as an ONNX model (`roadfuse export --onnx`): the whole inference network as one
// graph of standard operators, opset 13, written with Debian's ONNX protobuf library, for ONNX
// Runtime, TensorRT and other runtimes.
//
// The graph computes exactly FusionModel::forward in eval mode (fusion/model.cpp) followed by a
// sigmoid:
//   inputs   single/early fusion: "input" [batch, C, H, W] (the channels of data.inputs in order);
//            late, cross, cross_add, attention: one input per stream, named as the stream
//            ("rgb", "adi"), with its modality's channels. batch is dynamic (dim_param "batch"),
//            H and W are fixed at export.
//   pad      bottom/right up to multiples of 2^depth, per input (Pad: model.padding zeros ->
//            "constant", replicate -> "edge", reflect -> "reflect"); absent when H, W divide.
//   streams  Conv 3x3 pads 1 [-> BatchNormalization with the running stats] -> Relu, twice per
//            block; MaxPool 2x2 stride 2 after each encoder block; ConvTranspose 2x2 stride 2 and
//            Concat [upsampled, skip] on axis 1 in each decoder block; the skip is the routed
//            stream's (cross), or own + routed (Add, cross_add). Dropout is absent (inference).
//   attention  per level and stream: GlobalAveragePool -> Conv 1x1 -> Relu -> Conv 1x1 ->
//            Sigmoid -> Mul (channel gate); Conv 1x1 spatial logits, Concat on axis 1, Softmax on
//            axis 1, Slice per stream, Mul, Add (fusion/attention.h); one shared decoder "dec".
//   head     Concat of the last decoder maps in stream order (late, cross), Conv 1x1 -> "logits"
//            cropped back to H x W (Slice), Sigmoid -> "probability" [batch, 1, H, W].
// Initializers carry the state_dict names ("streams.rgb.enc.0.conv1.weight"); the constants of
// Pad and Slice are initializers named after their node ("pad.pads"). Nodes are named by their
// module path ("streams.rgb.enc.0.conv1", "streams.rgb.enc.0.relu1").
//
// Built without ONNX (CMake ROADFUSE_ONNX off), export_onnx throws saying so.
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "fusion/model.h"

namespace roadfuse::fusion {

struct OnnxExportOptions {
  int64_t height = 0, width = 0;  // the input size (> 0)
  bool logits_output = true;      // also output "logits" (before the sigmoid)
  std::string doc;                // the model's doc_string
  std::map<std::string, std::string> metadata;  // metadata_props ("roadfuse.config": JSON)
};

// One ONNX input: its name and the slice of the model input's channels it carries.
struct OnnxInput {
  std::string name;
  int channel_begin = 0, channel_end = 0;
};
// The inputs the export of `model` has, in order (also without ONNX support).
std::vector<OnnxInput> onnx_inputs(const FusionModel& model);

// The logits the exported graph computes for `input`: FusionModel::forward with fp32 convs,
// whatever the model's train.precision. The graph is fp32 (initializers and operators); a bf16
// model's own forward rounds the convs' operands to bf16, which moves its logits by about 1e-3
// (docs/INTEROP.md). What `export --sample` writes, so a runtime's outputs can be compared with it.
// The model's precision is the same afterwards. Needs no bf16 support and no ONNX support.
nn::Tensor onnx_graph_forward(FusionModel& model, const nn::Tensor& input);

// Whether this build can export (CMake ROADFUSE_ONNX).
bool onnx_export_available();

// The serialized ModelProto of `model` (its current weights, as in eval mode). Throws
// std::runtime_error when the size cannot run (reflect padding wider than the input) or without
// ONNX support.
std::string export_onnx(const FusionModel& model, const OnnxExportOptions& options);

}  // namespace roadfuse::fusion
