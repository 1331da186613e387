#pragma once
// Charts as inline SVG text for the self-contained report page (eval/report_html.h): no script,
// no id, no reference to anything outside the element, so a chart can be pasted anywhere.
// Plot areas are nested <svg> elements, which clip what lies outside them.
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace roadfuse::eval::svg {

// Text for HTML and SVG: & < > " ' as entities.
std::string escape(std::string_view text);

// Fixed-point with `decimals`; never "-0.00". Non-finite values as "0".
std::string number(double value, int decimals = 2);

// A distinct curve colour ("#1f77b4", ...), cycled over `index`.
std::string palette(std::size_t index);

// Diverging scale for t in [-1, 1] (clamped): -1 red, 0 white, +1 blue, as "#rrggbb".
std::string diverging(double t);

// Sequential scale for t in [0, 1] (clamped): near white to dark green, as "#rrggbb";
// readable_on() gives black or white text for such a background.
std::string sequential(double t);
std::string readable_on(const std::string& background);

// About `count` round tick values (steps of 1, 2 or 5 x 10^k) covering [lo, hi].
std::vector<double> ticks(double lo, double hi, int count = 5);

struct Point {
  double x = 0, y = 0;
};

struct Range {
  double lo = 0, hi = 1;
};

struct Series {
  std::string label;   // in the legend
  std::string colour;  // "#rrggbb"; palette(i) when empty
  std::vector<Point> points;
  bool dashed = false;
  std::vector<Point> marks;  // circled points (a MaxF point, the chosen epoch)
  std::string mark_title;    // their tooltip
};

struct LineChart {
  std::string title, x_label, y_label;
  std::optional<Range> x, y;  // from the data (with a margin) when not set
  int width = 620, height = 340;
  int legend_width = 180;  // the legend sits right of the plot, outside it; 0 for none
  bool integer_x = false;  // x ticks on whole numbers only (epochs)
  // A zoomed copy of the plot over (x, y), drawn in the plot's lower left, where the curves of
  // good PR curves never go.
  std::optional<Range> inset_x, inset_y;
};

// One polyline per series with its marks, axes with ticks and labels, the legend outside.
std::string line_chart(const std::vector<Series>& series, const LineChart& chart);

// Values per label as dots (one per fold), with the mean as a short bar: the spread of a metric
// over the folds of each model.
struct StripChart {
  std::string title, y_label;
  int width = 620, height = 300;
};
std::string strip_chart(const std::vector<std::string>& labels,
                        const std::vector<std::vector<double>>& values, const StripChart& chart);

}  // namespace roadfuse::eval::svg
