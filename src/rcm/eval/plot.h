// Line plots drawn with OpenCV (axes, ticks, grid, labels, legend) for the
// pictures of `rcm eval --report`.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace rcm {

struct PlotSeries {
  std::string label;      // legend entry
  std::vector<double> x;  // same length as y; non-finite points break the line
  std::vector<double> y;
  bool markers = true;    // a dot at each point
};

struct PlotOptions {
  // Texts.
  std::string title;
  std::string x_label;
  std::string y_label;
  // Axis ranges; points outside are clipped.
  double x_min = 0.0, x_max = 1.0;
  double y_min = 0.0, y_max = 1.0;
  // Distance between ticks (0: about 5 to 10 ticks chosen automatically).
  double x_tick = 0.0, y_tick = 0.0;
  // Picture size in pixels.
  int width = 640, height = 480;
  // Where the legend goes: "auto" (the corner that hides the fewest data
  // points), "bottom-right", "top-left", "top-right" or "bottom-left".
  std::string legend = "auto";

  // Throws rcm::Error naming the first bad field.
  void Check() const;
};

// An 8-bit BGR picture of the series. Throws rcm::Error when options fail
// Check() or a series' x and y differ in length.
cv::Mat RenderLinePlot(const std::vector<PlotSeries>& series, const PlotOptions& options);

// Plots side by side, scaled to a common height (for one picture with panels).
cv::Mat ConcatenatePlots(const std::vector<cv::Mat>& plots);

// The colour of series i (tab10 palette, BGR).
cv::Scalar SeriesColor(int i);

}  // namespace rcm
