#include "fusion/summary.h"

#include <algorithm>
#include <cstdio>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string_view>

#include "nn/autograd.h"
#include "nn/observer.h"

namespace roadfuse::fusion {

namespace {

// The rows of the summary, as the forward reports its layers.
class SummaryRows final : public nn::ForwardObserver {
 public:
  explicit SummaryRows(std::vector<SummaryRow>& rows) : rows_(rows) {}
  void layer(const std::string& path, std::string_view type, const nn::Tensor& output,
             int64_t params, int64_t macs, std::string_view note) override {
    rows_.push_back({path, std::string(type), output.shape(), params, macs, std::string(note)});
  }

 private:
  std::vector<SummaryRow>& rows_;
};

// Puts the model in eval mode for its lifetime (no batch-norm statistics updated, no dropout
// drawn) and then back in the mode it was in.
class EvalMode {
 public:
  explicit EvalMode(FusionModel& model) : model_(model), was_training_(model.is_training()) {
    model_.eval();
  }
  ~EvalMode() { model_.train(was_training_); }
  EvalMode(const EvalMode&) = delete;
  EvalMode& operator=(const EvalMode&) = delete;

 private:
  FusionModel& model_;
  bool was_training_;
};

}  // namespace

Summary summarize(FusionModel& model, int64_t height, int64_t width) {
  if (height < 1 || width < 1)
    throw std::runtime_error("summary: the input size must be positive, got " +
                             std::to_string(height) + "x" + std::to_string(width));
  Summary summary;
  summary.height = height;
  summary.width = width;
  auto [ph, pw] = model.padded_size(height, width);
  summary.padded_height = ph;
  summary.padded_width = pw;
  {
    EvalMode eval(model);
    nn::NoGradGuard no_grad;
    nn::ShapesOnlyGuard shapes_only;  // the rows need shapes, not values
    SummaryRows rows(summary.rows);
    model.forward(nn::Tensor::zeros({1, model.input_channels(), height, width}), rows);
  }
  // Shared weights (model.share_weights): each stream's use of a layer is a row, but its
  // parameters count once, at the first use; the notes say whose weights a row runs.
  std::map<std::string, std::string> first_use;  // weights' module path -> the row counting them
  const std::size_t streams = model.plan().streams.size();
  for (auto& r : summary.rows) {
    if (r.params == 0) continue;
    const std::string owner = model.weights_of(r.name);
    if (owner == r.name) {
      if (model.plan().stream_norms && r.type == "BatchNorm2d" && r.name.rfind("streams.", 0) == 0) {
        r.note = r.note.empty() ? "this stream's batch norm" : r.note + "; this stream's batch norm";
        summary.stream_norm_params += r.params;
      }
      continue;
    }
    const auto [it, first] = first_use.emplace(owner, r.name);
    std::string note;
    if (owner.rfind("shared.", 0) == 0) {
      if (first) {
        note = "weights " + owner + ", shared by the " + std::to_string(streams) + " streams";
        summary.shared_params += r.params;
      } else {
        note = "weights " + owner + ", counted at " + it->second;
        r.params = 0;
      }
    } else {
      note = "weights " + owner + " (this stream's stem)";
      summary.stem_params += r.params;
    }
    r.note = r.note.empty() ? note : r.note + "; " + note;
  }
  for (const auto& r : summary.rows) {
    summary.total_params += r.params;
    summary.total_macs += r.macs;
  }
  summary.shared_weights = model.plan().shared;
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
  if (s.shared_weights) {
    out << "shared weights: " << with_thousands(s.shared_params)
        << " parameters in \"shared\", run by every stream and counted once";
    if (s.stem_params) out << "; " << with_thousands(s.stem_params) << " in the per-stream stems";
    if (s.stream_norm_params)
      out << "; " << with_thousands(s.stream_norm_params) << " in the per-stream batch norm";
    out << "; " << with_thousands(s.total_params - s.shared_params - s.stem_params - s.stream_norm_params)
        << " in the rest (fusion, head)\n";
  }
  return out.str();
}

}  // namespace roadfuse::fusion
