#include "eval/svg.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

namespace roadfuse::eval::svg {

namespace {

const char* const kPalette[] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
                                "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"};

std::string hex(double r, double g, double b) {
  char buf[8];
  auto byte = [](double v) { return static_cast<int>(std::lround(std::clamp(v, 0.0, 255.0))); };
  std::snprintf(buf, sizeof buf, "#%02x%02x%02x", byte(r), byte(g), byte(b));
  return buf;
}

// The range of the data with a 4 % margin; a flat range gets +-0.5.
Range fitted(const std::vector<Series>& series, bool x_axis) {
  double lo = INFINITY, hi = -INFINITY;
  for (const Series& s : series)
    for (const Point& p : s.points) {
      const double v = x_axis ? p.x : p.y;
      if (!std::isfinite(v)) continue;
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
  if (!std::isfinite(lo)) return {0, 1};
  if (hi - lo < 1e-12) return {lo - 0.5, hi + 0.5};
  const double pad = (hi - lo) * 0.04;
  return {lo - pad, hi + pad};
}

// Decimals that tell the ticks apart.
int tick_decimals(const std::vector<double>& t) {
  if (t.size() < 2) return 2;
  const double step = std::abs(t[1] - t[0]);
  if (step <= 0) return 2;
  return std::clamp(static_cast<int>(std::ceil(-std::log10(step) - 1e-9)), 0, 6);
}

struct Frame {
  double left, top, width, height;
  Range x, y;
  bool integer_x = false;
  double px(double v) const { return left + (v - x.lo) / (x.hi - x.lo) * width; }
  double py(double v) const { return top + (1.0 - (v - y.lo) / (y.hi - y.lo)) * height; }
  // Inside a nested <svg> at (left, top): coordinates relative to it.
  double rx(double v) const { return px(v) - left; }
  double ry(double v) const { return py(v) - top; }
};

void polylines(std::ostringstream& out, const std::vector<Series>& series, const Frame& f,
               double stroke) {
  for (std::size_t i = 0; i < series.size(); ++i) {
    const Series& s = series[i];
    const std::string colour = s.colour.empty() ? palette(i) : s.colour;
    out << "<polyline fill=\"none\" stroke=\"" << colour << "\" stroke-width=\"" << number(stroke, 1)
        << "\"" << (s.dashed ? " stroke-dasharray=\"5 3\"" : "") << " points=\"";
    bool first = true;
    for (const Point& p : s.points) {
      if (!std::isfinite(p.x) || !std::isfinite(p.y)) continue;
      out << (first ? "" : " ") << number(f.rx(p.x), 1) << "," << number(f.ry(p.y), 1);
      first = false;
    }
    out << "\"/>";
    for (const Point& p : s.marks)
      out << "<circle cx=\"" << number(f.rx(p.x), 1) << "\" cy=\"" << number(f.ry(p.y), 1)
          << "\" r=\"4.5\" fill=\"none\" stroke=\"" << colour << "\" stroke-width=\"2\"><title>"
          << escape(s.label + (s.mark_title.empty() ? "" : ": " + s.mark_title)) << "</title></circle>";
  }
}

void axes(std::ostringstream& out, const Frame& f, double font) {
  std::vector<double> xt = ticks(f.x.lo, f.x.hi);
  const std::vector<double> yt = ticks(f.y.lo, f.y.hi);
  if (f.integer_x)
    std::erase_if(xt, [](double t) { return std::abs(t - std::round(t)) > 1e-9; });
  const int xd = tick_decimals(xt), yd = tick_decimals(yt);
  for (double t : xt) {
    const double x = f.px(t);
    out << "<line x1=\"" << number(x, 1) << "\" y1=\"" << number(f.top, 1) << "\" x2=\"" << number(x, 1)
        << "\" y2=\"" << number(f.top + f.height, 1) << "\" class=\"grid\"/>";
    out << "<text x=\"" << number(x, 1) << "\" y=\"" << number(f.top + f.height + font + 3, 1)
        << "\" text-anchor=\"middle\" font-size=\"" << number(font, 0) << "\">" << number(t, xd) << "</text>";
  }
  for (double t : yt) {
    const double y = f.py(t);
    out << "<line x1=\"" << number(f.left, 1) << "\" y1=\"" << number(y, 1) << "\" x2=\""
        << number(f.left + f.width, 1) << "\" y2=\"" << number(y, 1) << "\" class=\"grid\"/>";
    out << "<text x=\"" << number(f.left - 4, 1) << "\" y=\"" << number(y + font / 3, 1)
        << "\" text-anchor=\"end\" font-size=\"" << number(font, 0) << "\">" << number(t, yd) << "</text>";
  }
  out << "<rect x=\"" << number(f.left, 1) << "\" y=\"" << number(f.top, 1) << "\" width=\""
      << number(f.width, 1) << "\" height=\"" << number(f.height, 1)
      << "\" fill=\"none\" stroke=\"#444\"/>";
}

void open_svg(std::ostringstream& out, int width, int height, const std::string& title) {
  out << "<svg class=\"chart\" width=\"" << width << "\" height=\""
      << height << "\" viewBox=\"0 0 " << width << " " << height << "\" role=\"img\" aria-label=\""
      << escape(title) << "\" font-family=\"sans-serif\">";
  out << "<rect width=\"" << width << "\" height=\"" << height << "\" fill=\"#fff\"/>";
  if (!title.empty())
    out << "<text x=\"8\" y=\"17\" font-size=\"13\" font-weight=\"bold\">" << escape(title) << "</text>";
}

}  // namespace

std::string escape(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&#39;"; break;
      default: out += c;
    }
  }
  return out;
}

std::string number(double value, int decimals) {
  if (!std::isfinite(value)) value = 0;
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, value);
  std::string s = buf;
  if (s[0] == '-' && s.find_first_not_of("-0.") == std::string::npos) s.erase(0, 1);
  return s;
}

std::string palette(std::size_t index) { return kPalette[index % (sizeof kPalette / sizeof kPalette[0])]; }

std::string diverging(double t) {
  t = std::clamp(std::isfinite(t) ? t : 0.0, -1.0, 1.0);
  // White to #c0392b (below) or to #2166ac (above).
  if (t < 0) return hex(255 + (192 - 255) * -t, 255 + (57 - 255) * -t, 255 + (43 - 255) * -t);
  return hex(255 + (33 - 255) * t, 255 + (102 - 255) * t, 255 + (172 - 255) * t);
}

std::string sequential(double t) {
  t = std::clamp(std::isfinite(t) ? t : 0.0, 0.0, 1.0);
  // #f7fcf5 to #1b7837.
  return hex(247 + (27 - 247) * t, 252 + (120 - 252) * t, 245 + (55 - 245) * t);
}

std::string readable_on(const std::string& background) {
  if (background.size() != 7 || background[0] != '#') return "#000";
  const int r = std::stoi(background.substr(1, 2), nullptr, 16);
  const int g = std::stoi(background.substr(3, 2), nullptr, 16);
  const int b = std::stoi(background.substr(5, 2), nullptr, 16);
  return 0.299 * r + 0.587 * g + 0.114 * b < 140 ? "#fff" : "#000";
}

std::vector<double> ticks(double lo, double hi, int count) {
  if (!(hi > lo) || !std::isfinite(lo) || !std::isfinite(hi)) return {lo};
  const double raw = (hi - lo) / std::max(1, count);
  const double magnitude = std::pow(10.0, std::floor(std::log10(raw)));
  double step = magnitude;
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (m * magnitude >= raw) {
      step = m * magnitude;
      break;
    }
  std::vector<double> out;
  for (double t = std::ceil(lo / step - 1e-9) * step; t <= hi + step * 1e-9; t += step)
    out.push_back(std::abs(t) < step * 1e-9 ? 0.0 : t);
  return out;
}

std::string line_chart(const std::vector<Series>& series, const LineChart& chart) {
  std::ostringstream out;
  const double font = 11;
  const double left = 58, top = chart.title.empty() ? 12 : 28, bottom = 40, right_pad = 12;
  Frame f;
  f.left = left;
  f.top = top;
  f.width = std::max(60.0, chart.width - left - right_pad - chart.legend_width);
  f.height = std::max(40.0, chart.height - top - bottom);
  f.x = chart.x ? *chart.x : fitted(series, true);
  f.y = chart.y ? *chart.y : fitted(series, false);
  f.integer_x = chart.integer_x;
  open_svg(out, chart.width, chart.height, chart.title);
  axes(out, f, font);
  out << "<text x=\"" << number(f.left + f.width / 2, 1) << "\" y=\"" << chart.height - 6
      << "\" text-anchor=\"middle\" font-size=\"12\">" << escape(chart.x_label) << "</text>";
  out << "<text transform=\"translate(13 " << number(f.top + f.height / 2, 1)
      << ") rotate(-90)\" text-anchor=\"middle\" font-size=\"12\">" << escape(chart.y_label) << "</text>";
  out << "<svg x=\"" << number(f.left, 1) << "\" y=\"" << number(f.top, 1) << "\" width=\""
      << number(f.width, 1) << "\" height=\"" << number(f.height, 1) << "\">";
  polylines(out, series, f, 1.6);
  out << "</svg>";

  if (chart.inset_x && chart.inset_y) {
    Frame z;
    z.left = f.left + f.width * 0.12;
    z.top = f.top + f.height * 0.42;
    z.width = f.width * 0.42;
    z.height = f.height * 0.44;
    z.x = *chart.inset_x;
    z.y = *chart.inset_y;
    out << "<rect x=\"" << number(z.left, 1) << "\" y=\"" << number(z.top, 1) << "\" width=\""
        << number(z.width, 1) << "\" height=\"" << number(z.height, 1) << "\" fill=\"#fff\"/>";
    axes(out, z, 9);
    out << "<svg x=\"" << number(z.left, 1) << "\" y=\"" << number(z.top, 1) << "\" width=\""
        << number(z.width, 1) << "\" height=\"" << number(z.height, 1) << "\">";
    polylines(out, series, z, 1.3);
    out << "</svg><text x=\"" << number(z.left + 4, 1) << "\" y=\"" << number(z.top - 4, 1)
        << "\" font-size=\"10\" fill=\"#444\">zoom</text>";
  }

  if (chart.legend_width > 0) {
    const double x = f.left + f.width + right_pad;
    double y = f.top + 6;
    for (std::size_t i = 0; i < series.size(); ++i) {
      const Series& s = series[i];
      if (s.label.empty()) continue;
      const std::string colour = s.colour.empty() ? palette(i) : s.colour;
      out << "<line x1=\"" << number(x, 1) << "\" y1=\"" << number(y, 1) << "\" x2=\"" << number(x + 22, 1)
          << "\" y2=\"" << number(y, 1) << "\" stroke=\"" << colour << "\" stroke-width=\"2\""
          << (s.dashed ? " stroke-dasharray=\"5 3\"" : "") << "/>";
      out << "<text x=\"" << number(x + 27, 1) << "\" y=\"" << number(y + 4, 1) << "\" font-size=\"11\">"
          << escape(s.label) << "</text>";
      y += 16;
    }
  }
  out << "</svg>";
  return out.str();
}

std::string strip_chart(const std::vector<std::string>& labels,
                        const std::vector<std::vector<double>>& values, const StripChart& chart) {
  std::ostringstream out;
  std::vector<Series> all(1);
  for (const auto& v : values)
    for (double y : v) all[0].points.push_back({0, y});
  Frame f;
  f.left = 58;
  f.top = chart.title.empty() ? 12 : 28;
  // Room right of the plot for the last label, which slants down to the right.
  f.width = std::max(60.0, chart.width - f.left - 70.0);
  f.height = std::max(40.0, chart.height - f.top - 90.0);
  f.x = {0, static_cast<double>(std::max<std::size_t>(1, labels.size()))};
  f.y = fitted(all, false);
  open_svg(out, chart.width, chart.height, chart.title);
  const std::vector<double> yt = ticks(f.y.lo, f.y.hi);
  const int yd = tick_decimals(yt);
  for (double t : yt)
    out << "<line x1=\"" << number(f.left, 1) << "\" y1=\"" << number(f.py(t), 1) << "\" x2=\""
        << number(f.left + f.width, 1) << "\" y2=\"" << number(f.py(t), 1) << "\" class=\"grid\"/>"
        << "<text x=\"" << number(f.left - 4, 1) << "\" y=\"" << number(f.py(t) + 4, 1)
        << "\" text-anchor=\"end\" font-size=\"11\">" << number(t, yd) << "</text>";
  out << "<rect x=\"" << number(f.left, 1) << "\" y=\"" << number(f.top, 1) << "\" width=\""
      << number(f.width, 1) << "\" height=\"" << number(f.height, 1) << "\" fill=\"none\" stroke=\"#444\"/>";
  out << "<text transform=\"translate(13 " << number(f.top + f.height / 2, 1)
      << ") rotate(-90)\" text-anchor=\"middle\" font-size=\"12\">" << escape(chart.y_label) << "</text>";
  for (std::size_t i = 0; i < labels.size(); ++i) {
    const double cx = f.px(static_cast<double>(i) + 0.5);
    const double half = f.width / static_cast<double>(labels.size()) * 0.3;
    const std::vector<double>& v = i < values.size() ? values[i] : std::vector<double>{};
    for (std::size_t k = 0; k < v.size(); ++k)
      out << "<circle cx=\"" << number(cx + (static_cast<double>(k) - (v.size() - 1) / 2.0) * 4, 1) << "\" cy=\""
          << number(f.py(v[k]), 1) << "\" r=\"3.5\" fill=\"" << palette(0) << "\"><title>"
          << escape(labels[i]) << ": " << number(v[k], 2) << "</title></circle>";
    if (!v.empty()) {
      double mean = 0;
      for (double y : v) mean += y;
      mean /= static_cast<double>(v.size());
      out << "<line x1=\"" << number(cx - half, 1) << "\" y1=\"" << number(f.py(mean), 1) << "\" x2=\""
          << number(cx + half, 1) << "\" y2=\"" << number(f.py(mean), 1)
          << "\" stroke=\"#d62728\" stroke-width=\"2\"><title>" << escape(labels[i]) << " mean "
          << number(mean, 2) << "</title></line>";
    }
    out << "<text transform=\"translate(" << number(cx + 4, 1) << " " << number(f.top + f.height + 8, 1)
        << ") rotate(40)\" font-size=\"11\">" << escape(labels[i]) << "</text>";
  }
  out << "</svg>";
  return out.str();
}

}  // namespace roadfuse::eval::svg
