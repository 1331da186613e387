#include "nn/observer.h"

#include "nn/layers.h"

namespace roadfuse::nn {

ForwardScope ForwardScope::join(std::string_view name) const {
  std::string path = path_;
  if (!path.empty()) path += '.';
  path += name;
  return ForwardScope(*observer_, std::move(path));
}

void ForwardScope::report(std::string_view name, std::string_view type, const Tensor& output,
                          int64_t params, int64_t macs, std::string_view note) const {
  observer_->layer(join(name).path(), type, output, params, macs, note);
}

void ForwardScope::report_conv(std::string_view name, const Conv2d& layer,
                               const Tensor& output) const {
  report(name, "Conv2d", output, layer.parameter_count(),
         output.numel() * layer.in_channels * layer.kernel * layer.kernel, {});
}

void ForwardScope::report_conv_transpose(std::string_view name, const ConvTranspose2d& layer,
                                         const Tensor& input, const Tensor& output) const {
  report(name, "ConvTranspose2d", output, layer.parameter_count(),
         input.numel() * layer.out_channels * layer.kernel * layer.kernel, {});
}

void ForwardScope::report_batch_norm(std::string_view name, const BatchNorm2d& layer,
                                     const Tensor& output) const {
  report(name, "BatchNorm2d", output, layer.parameter_count(), 0, {});
}

}  // namespace roadfuse::nn
