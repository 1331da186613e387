#pragma once
// Forward observers: a forward pass can report each layer it runs, in order, to an observer, so
// that a model summary or an activation trace follows the model's own forward instead of
// describing its topology a second time.
//
// The forward passes a ForwardScope down its calls: the observer (or none) and the module path
// it is at ("streams.rgb.enc.0", the names of Module's tree and of state_dict keys). Without an
// observer every call below is one null-pointer check: no path is built and nothing is
// reported, so the forward computes exactly what it computes unobserved.
#include <cstdint>
#include <string>
#include <string_view>
#include <utility>

#include "nn/tensor.h"

namespace roadfuse::nn {

class BatchNorm2d;
class Conv2d;
class ConvTranspose2d;

class ForwardObserver {
 public:
  virtual ~ForwardObserver() = default;
  // A layer or op that has run: its path ("streams.rgb.enc.0.conv1"), type ("Conv2d"), output,
  // parameter count, multiply-accumulates and a note ("skip: streams.adi.enc.3").
  virtual void layer(const std::string& path, std::string_view type, const Tensor& output,
                     int64_t params, int64_t macs, std::string_view note) {}
  // The output of a composite module (a block of layers, "streams.rgb.enc.0").
  virtual void module_output(const std::string& path, const Tensor& output) {}
  // True: a conv followed by a ReLU runs as two ops and the conv's report carries its output
  // before the ReLU (which would hide a NaN). Same values either way; fused by default.
  virtual bool wants_pre_activations() const { return false; }
};

class ForwardScope {
 public:
  ForwardScope() = default;  // unobserved
  explicit ForwardScope(ForwardObserver& observer, std::string path = {})
      : observer_(&observer), path_(std::move(path)) {}

  explicit operator bool() const { return observer_ != nullptr; }
  // Whether the observer asks for the convs' outputs before their ReLU (ForwardObserver).
  bool pre_activations() const { return observer_ && observer_->wants_pre_activations(); }
  const std::string& path() const { return path_; }

  // The scope of a child module: "<path>.<name>", or "<path>.<index>" in a list.
  ForwardScope child(std::string_view name) const {
    return observer_ ? join(name) : ForwardScope();
  }
  ForwardScope child(int64_t index) const {
    return observer_ ? join(std::to_string(index)) : ForwardScope();
  }

  // Reports the layer `name` of this module. MACs count the convolutions' multiply-accumulates
  // only (as ptflops/thop): conv2d out_elems * C_in * k * k, conv_transpose2d in_elems * C_out *
  // k * k; every other op reports 0 MACs and 0 parameters.
  void conv(std::string_view name, const Conv2d& layer, const Tensor& output) const {
    if (observer_) report_conv(name, layer, output);
  }
  void conv_transpose(std::string_view name, const ConvTranspose2d& layer, const Tensor& input,
                      const Tensor& output) const {
    if (observer_) report_conv_transpose(name, layer, input, output);
  }
  void batch_norm(std::string_view name, const BatchNorm2d& layer, const Tensor& output) const {
    if (observer_) report_batch_norm(name, layer, output);
  }
  // An op without parameters ("MaxPool2d", "Concat"). A note that has to be built should be
  // built only when observed: `if (scope) scope.op(..., "channels " + ...)`.
  void op(std::string_view name, std::string_view type, const Tensor& output,
          std::string_view note = {}) const {
    if (observer_) report(name, type, output, 0, 0, note);
  }
  // The output of this scope's module.
  void output(const Tensor& output) const {
    if (observer_) observer_->module_output(path_, output);
  }

 private:
  ForwardScope join(std::string_view name) const;
  void report(std::string_view name, std::string_view type, const Tensor& output, int64_t params,
              int64_t macs, std::string_view note) const;
  void report_conv(std::string_view name, const Conv2d& layer, const Tensor& output) const;
  void report_conv_transpose(std::string_view name, const ConvTranspose2d& layer,
                             const Tensor& input, const Tensor& output) const;
  void report_batch_norm(std::string_view name, const BatchNorm2d& layer,
                         const Tensor& output) const;

  ForwardObserver* observer_ = nullptr;
  std::string path_;
};

}  // namespace roadfuse::nn
