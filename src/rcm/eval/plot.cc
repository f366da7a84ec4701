#include "rcm/eval/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <opencv2/imgproc.hpp>

#include "rcm/util/check.h"

namespace rcm {
namespace {

constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
const cv::Scalar kBlack(0, 0, 0), kGrey(120, 120, 120), kGrid(225, 225, 225),
    kWhite(255, 255, 255);

// A "nice" tick step (1, 2 or 5 times a power of ten) giving 5 to 10 ticks.
double NiceStep(double range) {
  const double raw = range / 6.0;
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    if (m * p >= raw) return m * p;
  }
  return 10 * p;
}

std::string TickLabel(double v, double step) {
  char buf[32];
  const int decimals = step >= 1 ? 0 : static_cast<int>(std::ceil(-std::log10(step) - 1e-9));
  std::snprintf(buf, sizeof(buf), "%.*f", decimals, std::abs(v) < step * 1e-6 ? 0.0 : v);
  return buf;
}

cv::Size TextSize(const std::string& text, double scale, int thickness, int* baseline = nullptr) {
  int b = 0;
  const cv::Size s = cv::getTextSize(text, kFont, scale, thickness, &b);
  if (baseline) *baseline = b;
  return s;
}

void PutText(cv::Mat& img, const std::string& text, cv::Point org, double scale,
             const cv::Scalar& color, int thickness = 1) {
  cv::putText(img, text, org, kFont, scale, color, thickness, cv::LINE_AA);
}

// Text rotated by 90 degrees (reading bottom to top), centred at `center`.
void PutVerticalText(cv::Mat& img, const std::string& text, cv::Point center, double scale) {
  int baseline = 0;
  const cv::Size s = TextSize(text, scale, 1, &baseline);
  cv::Mat patch(s.height + baseline + 4, s.width + 4, CV_8UC3, kWhite);
  PutText(patch, text, {2, s.height + 2}, scale, kBlack);
  cv::Mat rotated;
  cv::rotate(patch, rotated, cv::ROTATE_90_COUNTERCLOCKWISE);
  cv::Rect roi(center.x - rotated.cols / 2, center.y - rotated.rows / 2, rotated.cols,
               rotated.rows);
  roi &= cv::Rect(0, 0, img.cols, img.rows);
  if (roi.area() > 0) rotated(cv::Rect(0, 0, roi.width, roi.height)).copyTo(img(roi));
}

}  // namespace

void PlotOptions::Check() const {
  RCM_CHECK(std::isfinite(x_min) && std::isfinite(x_max) && x_max > x_min,
            "PlotOptions: x range [", x_min, ", ", x_max, "] is empty");
  RCM_CHECK(std::isfinite(y_min) && std::isfinite(y_max) && y_max > y_min,
            "PlotOptions: y range [", y_min, ", ", y_max, "] is empty");
  RCM_CHECK(x_tick >= 0 && y_tick >= 0, "PlotOptions: ticks must be >= 0");
  RCM_CHECK(width >= 200 && height >= 150, "PlotOptions: picture ", width, "x", height,
            " is too small (at least 200x150)");
  RCM_CHECK(legend == "auto" || legend == "bottom-right" || legend == "top-left" || legend == "top-right" ||
                legend == "bottom-left",
            "PlotOptions.legend '", legend, "' is not a corner");
}

cv::Scalar SeriesColor(int i) {
  static const cv::Scalar kPalette[] = {
      {180, 119, 31}, {14, 127, 255}, {44, 160, 44},   {40, 39, 214},  {189, 103, 148},
      {75, 86, 140},  {194, 119, 227}, {127, 127, 127}, {34, 189, 188}, {207, 190, 23}};
  return kPalette[((i % 10) + 10) % 10];
}

cv::Mat RenderLinePlot(const std::vector<PlotSeries>& series, const PlotOptions& o) {
  o.Check();
  for (const PlotSeries& s : series) {
    RCM_CHECK(s.x.size() == s.y.size(), "plot series '", s.label, "' has ", s.x.size(),
              " x values but ", s.y.size(), " y values");
  }
  cv::Mat img(o.height, o.width, CV_8UC3, kWhite);
  const double scale = std::clamp(o.width / 1100.0, 0.4, 0.7);
  const int text_h = TextSize("0", scale, 1).height;

  const double x_step = o.x_tick > 0 ? o.x_tick : NiceStep(o.x_max - o.x_min);
  const double y_step = o.y_tick > 0 ? o.y_tick : NiceStep(o.y_max - o.y_min);
  int y_label_w = 0;
  for (double v = std::ceil(o.y_min / y_step - 1e-9) * y_step; v <= o.y_max + 1e-9 * y_step;
       v += y_step) {
    y_label_w = std::max(y_label_w, TextSize(TickLabel(v, y_step), scale, 1).width);
  }
  // Plot area.
  const int left = 14 + 2 * text_h + y_label_w + 14;
  const int right = o.width - 20;
  const int top = o.title.empty() ? 20 : 24 + 2 * text_h;
  const int bottom = o.height - (16 + 3 * text_h + 10);
  const cv::Rect area(left, top, right - left, bottom - top);
  auto px = [&](double x) { return area.x + (x - o.x_min) / (o.x_max - o.x_min) * area.width; };
  auto py = [&](double y) {
    return area.y + area.height - (y - o.y_min) / (o.y_max - o.y_min) * area.height;
  };

  // Grid, ticks and tick labels.
  for (double v = std::ceil(o.x_min / x_step - 1e-9) * x_step; v <= o.x_max + 1e-9 * x_step;
       v += x_step) {
    const int x = static_cast<int>(std::lround(px(v)));
    cv::line(img, {x, area.y}, {x, area.y + area.height}, kGrid, 1);
    cv::line(img, {x, area.y + area.height}, {x, area.y + area.height + 5}, kBlack, 1);
    const std::string label = TickLabel(v, x_step);
    const cv::Size s = TextSize(label, scale, 1);
    PutText(img, label, {x - s.width / 2, area.y + area.height + 10 + s.height}, scale, kBlack);
  }
  for (double v = std::ceil(o.y_min / y_step - 1e-9) * y_step; v <= o.y_max + 1e-9 * y_step;
       v += y_step) {
    const int y = static_cast<int>(std::lround(py(v)));
    cv::line(img, {area.x, y}, {area.x + area.width, y}, kGrid, 1);
    cv::line(img, {area.x - 5, y}, {area.x, y}, kBlack, 1);
    const std::string label = TickLabel(v, y_step);
    const cv::Size s = TextSize(label, scale, 1);
    PutText(img, label, {area.x - 9 - s.width, y + s.height / 2}, scale, kBlack);
  }
  cv::rectangle(img, area, kBlack, 1);

  // Texts.
  if (!o.title.empty()) {
    const cv::Size s = TextSize(o.title, scale * 1.15, 2);
    PutText(img, o.title, {(o.width - s.width) / 2, 12 + s.height}, scale * 1.15, kBlack, 2);
  }
  if (!o.x_label.empty()) {
    const cv::Size s = TextSize(o.x_label, scale, 1);
    PutText(img, o.x_label, {area.x + (area.width - s.width) / 2, o.height - 12}, scale, kBlack);
  }
  if (!o.y_label.empty()) {
    PutVerticalText(img, o.y_label, {12 + text_h / 2 + 2, area.y + area.height / 2}, scale);
  }

  // Series, clipped to the plot area.
  cv::Mat canvas = img(area);
  const cv::Point offset(area.x, area.y);
  for (std::size_t i = 0; i < series.size(); ++i) {
    const PlotSeries& s = series[i];
    const cv::Scalar color = SeriesColor(static_cast<int>(i));
    constexpr int kShift = 4;  // sub-pixel drawing
    auto to_pt = [&](std::size_t j) {
      return cv::Point(static_cast<int>(std::lround((px(s.x[j]) - offset.x) * (1 << kShift))),
                       static_cast<int>(std::lround((py(s.y[j]) - offset.y) * (1 << kShift))));
    };
    auto finite = [&](std::size_t j) { return std::isfinite(s.x[j]) && std::isfinite(s.y[j]); };
    for (std::size_t j = 1; j < s.x.size(); ++j) {
      if (finite(j - 1) && finite(j)) {
        cv::line(canvas, to_pt(j - 1), to_pt(j), color, 2, cv::LINE_AA, kShift);
      }
    }
    if (s.markers) {
      for (std::size_t j = 0; j < s.x.size(); ++j) {
        if (finite(j)) cv::circle(canvas, to_pt(j), 4 << kShift, color, -1, cv::LINE_AA, kShift);
      }
    }
  }
  cv::rectangle(img, area, kBlack, 1);

  // Legend.
  if (!series.empty()) {
    int w = 0;
    for (const PlotSeries& s : series) w = std::max(w, TextSize(s.label, scale, 1).width);
    const int row = text_h + 10;
    const int box_w = w + 50, box_h = static_cast<int>(series.size()) * row + 10;
    auto corner_box = [&](const std::string& corner) {
      const bool at_right = corner.find("right") != std::string::npos;
      const bool at_bottom = corner.find("bottom") != std::string::npos;
      return cv::Rect(at_right ? area.x + area.width - box_w - 10 : area.x + 10,
                      at_bottom ? area.y + area.height - box_h - 10 : area.y + 10, box_w, box_h);
    };
    cv::Rect box = corner_box(o.legend);
    if (o.legend == "auto") {
      // Count the data (points and points along the lines) each corner would hide.
      int best = -1;
      for (const char* corner : {"bottom-right", "top-left", "top-right", "bottom-left"}) {
        const cv::Rect candidate = corner_box(corner);
        int hidden = 0;
        for (const PlotSeries& s : series) {
          for (std::size_t j = 0; j < s.x.size(); ++j) {
            const int steps = j == 0 ? 1 : 20;
            for (int k = 0; k < steps; ++k) {
              const double f = static_cast<double>(k) / steps;
              const double x = j == 0 ? s.x[0] : s.x[j - 1] + f * (s.x[j] - s.x[j - 1]);
              const double y = j == 0 ? s.y[0] : s.y[j - 1] + f * (s.y[j] - s.y[j - 1]);
              if (std::isfinite(x) && std::isfinite(y)) {
                hidden += candidate.contains(cv::Point(static_cast<int>(px(x)),
                                                       static_cast<int>(py(y))));
              }
            }
          }
        }
        if (best < 0 || hidden < best) {
          best = hidden;
          box = candidate;
        }
      }
    }
    const int bx = box.x, by = box.y;
    cv::rectangle(img, box, kWhite, -1);
    cv::rectangle(img, box, kGrey, 1);
    for (std::size_t i = 0; i < series.size(); ++i) {
      const int y = by + 5 + static_cast<int>(i) * row + row / 2;
      const cv::Scalar color = SeriesColor(static_cast<int>(i));
      cv::line(img, {bx + 8, y}, {bx + 34, y}, color, 2, cv::LINE_AA);
      if (series[i].markers) cv::circle(img, {bx + 21, y}, 4, color, -1, cv::LINE_AA);
      PutText(img, series[i].label, {bx + 42, y + text_h / 2}, scale, kBlack);
    }
  }
  return img;
}

cv::Mat ConcatenatePlots(const std::vector<cv::Mat>& plots) {
  RCM_CHECK(!plots.empty(), "ConcatenatePlots: no plots");
  const int h = plots.front().rows;
  std::vector<cv::Mat> scaled;
  for (const cv::Mat& p : plots) {
    RCM_CHECK(!p.empty() && p.type() == CV_8UC3, "ConcatenatePlots: plots must be 8-bit BGR");
    if (p.rows == h) {
      scaled.push_back(p);
    } else {
      cv::Mat s;
      cv::resize(p, s, cv::Size(std::max(1, p.cols * h / p.rows), h), 0, 0, cv::INTER_AREA);
      scaled.push_back(s);
    }
  }
  cv::Mat out;
  cv::hconcat(scaled, out);
  return out;
}

}  // namespace rcm
