#pragma once
// Pictures of results: the per-frame overlay of the thesis' figure 4.2 and PR curves.
#include <opencv2/core.hpp>

#include <string>
#include <vector>

#include "eval/metrics.h"

namespace roadfuse::eval {

// Blends the outcome at threshold byte k onto the image: true positives green, false positives
// blue, false negatives red; true negatives and invalid pixels are left as they are.
// image: CV_8UC3 BGR (or CV_8U grey, shown as BGR); probability: CV_8U or CV_32F; road, valid:
// CV_8U, same size. alpha is the colour's weight. Returns CV_8UC3 BGR.
cv::Mat overlay_outcome(const cv::Mat& image, const cv::Mat& probability, const cv::Mat& road,
                        const cv::Mat& valid, int threshold_byte, double alpha = 0.5,
                        const std::string& what = "image");

// The overlay with its colour key (TP green, FP blue, FN red) in a white strip below it.
cv::Mat with_outcome_key(const cv::Mat& overlay);

// One curve of a PR plot.
struct PrSeries {
  std::string label;  // "um", or a model name
  PrCurve curve;
  RoadMetrics metrics;  // its MaxF point is marked
};

// The thresholds of a curve's real operating points, from the highest threshold down: those
// above every predicted probability (nothing predicted: precision and recall 0) are left out,
// so a curve starts at its first real point, not at (0, 0).
std::vector<int> real_curve_points(const PrCurve& curve);

// Precision (y) against recall (x), both on [0, 1], with axes, ticks, labels, a legend right of
// the plot (label, "MaxF 97.02  AP 93.10") and each curve's MaxF point circled. At least 400x150
// pixels. Returns CV_8UC3 BGR.
cv::Mat pr_curve_image(const std::vector<PrSeries>& series, const std::string& title = "",
                       int width = 960, int height = 600);

// One series per category of an evaluator (KITTI order, "all" last).
std::vector<PrSeries> pr_series_by_category(const RoadEvaluator& evaluator);

// The spatial gate of an attention-fusion model on one frame (which sensor the model trusts
// where): one panel per stream, stacked top to bottom, each the stream's weight (0..1, CV_32F at
// any size, resized to the image) as a heat map (OpenCV's "jet": blue 0, red 1) blended over
// the grey camera image, with the stream's name and its mean weight written on it.
// image: CV_8UC3 BGR; weights[s] and names[s] per stream. Returns CV_8UC3 BGR.
cv::Mat gate_picture(const cv::Mat& image, const std::vector<cv::Mat>& weights,
                     const std::vector<std::string>& names);

// PNG through a temp file and a rename (nn::write_file_atomic); throws naming the path.
void write_png_atomic(const std::string& path, const cv::Mat& image);

}  // namespace roadfuse::eval
