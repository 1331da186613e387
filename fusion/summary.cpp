#include "fusion/summary.h"

#include <algorithm>
#include <cstdio>
#include <sstream>
#include <stdexcept>

namespace roadfuse::fusion {

namespace {

struct Builder {
  Summary& summary;
  void add(std::string name, std::string type, nn::Shape out, int64_t params, int64_t macs,
           std::string note = "") {
    summary.rows.push_back({std::move(name), std::move(type), std::move(out), params, macs,
                            std::move(note)});
  }
  // A 3x3 / 1x1 "same" conv; returns its output shape.
  nn::Shape conv(const std::string& name, const nn::Conv2d& c, const nn::Shape& in) {
    nn::Shape out = {1, c.out_channels, nn::conv_output_size(in[2], c.kernel, c.options),
                     nn::conv_output_size(in[3], c.kernel, c.options)};
    add(name, "Conv2d", out, c.parameter_count(),
        nn::numel_of(out) * c.in_channels * c.kernel * c.kernel);
    return out;
  }
  nn::Shape up(const std::string& name, const nn::ConvTranspose2d& c, const nn::Shape& in) {
    nn::Shape out = {1, c.out_channels, nn::conv_transpose_output_size(in[2], c.kernel, c.options),
                     nn::conv_transpose_output_size(in[3], c.kernel, c.options)};
    add(name, "ConvTranspose2d", out, c.parameter_count(),
        nn::numel_of(in) * c.out_channels * c.kernel * c.kernel);
    return out;
  }
  nn::Shape block(const std::string& prefix, const ConvBlock& b, nn::Shape h) {
    h = conv(prefix + ".conv1", *b.conv1, h);
    if (b.bn1) add(prefix + ".bn1", "BatchNorm2d", h, b.bn1->parameter_count(), 0);
    h = conv(prefix + ".conv2", *b.conv2, h);
    if (b.bn2) add(prefix + ".bn2", "BatchNorm2d", h, b.bn2->parameter_count(), 0);
    return h;
  }
};

}  // namespace

Summary summarize(const FusionModel& model, int64_t height, int64_t width) {
  if (height < 1 || width < 1)
    throw std::runtime_error("summary: the input size must be positive, got " +
                             std::to_string(height) + "x" + std::to_string(width));
  Summary summary;
  Builder b{summary};
  summary.height = height;
  summary.width = width;
  auto [ph, pw] = model.padded_size(height, width);
  summary.padded_height = ph;
  summary.padded_width = pw;
  const int depth = model.depth();
  const FusionPlan& plan = model.plan();

  nn::Shape input = {1, model.input_channels(), height, width};
  b.add("input", "Input", input, 0, 0);
  if (ph != height || pw != width) b.add("pad", "Pad2d", {1, input[1], ph, pw}, 0, 0, "bottom/right");

  std::vector<std::vector<nn::Shape>> skips(plan.streams.size());
  std::vector<nn::Shape> bottoms(plan.streams.size());
  for (std::size_t s = 0; s < plan.streams.size(); ++s) {
    const StreamPlan& sp = plan.streams[s];
    const UNetStream& stream = *model.streams()[s];
    const std::string prefix = "streams." + sp.name;
    nn::Shape h = {1, sp.channel_end - sp.channel_begin, ph, pw};
    if (plan.streams.size() > 1)
      b.add(prefix + ".input", "Slice", h, 0, 0,
            "channels " + std::to_string(sp.channel_begin) + ".." + std::to_string(sp.channel_end));
    for (int level = 0; level < depth; ++level) {
      const std::string name = prefix + ".enc." + std::to_string(level);
      h = b.block(name, stream.encoder()[level], h);
      skips[s].push_back(h);
      h = {1, h[1], h[2] / 2, h[3] / 2};
      b.add(name + ".pool", "MaxPool2d", h, 0, 0);
    }
    h = b.block(prefix + ".bottleneck", stream.bottleneck(), h);
    if (stream.options().dropout > 0)
      b.add(prefix + ".bottleneck.dropout", "Dropout", h, 0, 0);
    bottoms[s] = h;
  }
  nn::Shape fused = {1, 0, ph, pw};
  for (std::size_t s = 0; s < plan.streams.size(); ++s) {
    const StreamPlan& sp = plan.streams[s];
    const UNetStream& stream = *model.streams()[s];
    const std::string prefix = "streams." + sp.name;
    const std::string source = "streams." + plan.streams[sp.skip_source].name;
    nn::Shape h = bottoms[s];
    for (int block = 0; block < depth; ++block) {
      const int level = depth - 1 - block;
      const std::string name = prefix + ".dec." + std::to_string(block);
      const ConvBlock& dec = stream.decoder()[block];
      h = b.up(name + ".up", *dec.up, h);
      const nn::Shape& skip = skips[sp.skip_source][level];
      std::string from = source + ".enc." + std::to_string(level);
      if (plan.skip_merge == SkipMerge::Add) {
        b.add(name + ".skip_add", "Add", skip, 0, 0,
              prefix + ".enc." + std::to_string(level) + " + " + from);
        from = "the sum";
      }
      b.add(name + ".concat", "Concat", {1, h[1] + skip[1], h[2], h[3]}, 0, 0, "skip: " + from);
      h = b.block(name, dec, {1, h[1] + skip[1], h[2], h[3]});
    }
    fused[1] += h[1];
  }
  if (plan.streams.size() > 1) b.add("fuse", "Concat", fused, 0, 0, "last decoder maps");
  nn::Shape logits = b.conv("head", model.head(), fused);
  if (ph != height || pw != width) b.add("crop", "Crop2d", {1, 1, height, width}, 0, 0);
  (void)logits;
  for (const auto& r : summary.rows) {
    summary.total_params += r.params;
    summary.total_macs += r.macs;
  }
  return summary;
}

std::string with_thousands(int64_t value) {
  std::string digits = std::to_string(value < 0 ? -value : value);
  std::string out;
  for (std::size_t i = 0; i < digits.size(); ++i) {
    if (i && (digits.size() - i) % 3 == 0) out += ',';
    out += digits[i];
  }
  return value < 0 ? "-" + out : out;
}

namespace {
std::string gmac(int64_t macs) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2f GMAC", static_cast<double>(macs) / 1e9);
  return buf;
}
std::string mmac(int64_t macs) {
  if (macs == 0) return "-";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1fM", static_cast<double>(macs) / 1e6);
  return buf;
}
}  // namespace

std::string format_summary(const Summary& s) {
  std::size_t name_w = 5, type_w = 4, shape_w = 12;
  for (const auto& r : s.rows) {
    name_w = std::max(name_w, r.name.size());
    type_w = std::max(type_w, r.type.size());
    shape_w = std::max(shape_w, nn::shape_str(r.output).size());
  }
  auto pad = [](const std::string& text, std::size_t w, bool right = false) {
    std::string fill(w > text.size() ? w - text.size() : 0, ' ');
    return right ? fill + text : text + fill;
  };
  std::ostringstream out;
  out << pad("layer", name_w) << "  " << pad("type", type_w) << "  " << pad("output", shape_w)
      << "  " << pad("params", 12, true) << "  " << pad("MACs", 9, true) << "\n";
  out << std::string(name_w + type_w + shape_w + 12 + 9 + 8, '-') << "\n";
  for (const auto& r : s.rows) {
    out << pad(r.name, name_w) << "  " << pad(r.type, type_w) << "  "
        << pad(nn::shape_str(r.output), shape_w) << "  "
        << pad(r.params ? with_thousands(r.params) : "-", 12, true) << "  "
        << pad(mmac(r.macs), 9, true);
    if (!r.note.empty()) out << "  " << r.note;
    out << "\n";
  }
  out << std::string(name_w + type_w + shape_w + 12 + 9 + 8, '-') << "\n";
  out << "total: " << with_thousands(s.total_params) << " parameters, " << gmac(s.total_macs)
      << " (" << with_thousands(s.total_macs) << " MACs) per " << s.height << "x" << s.width
      << " image";
  if (s.padded_height != s.height || s.padded_width != s.width)
    out << " (run at " << s.padded_height << "x" << s.padded_width << ")";
  out << "\n";
  return out.str();
}

}  // namespace roadfuse::fusion
