#include "rcm/matching/draw_matches.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "rcm/io/image.h"
#include "rcm/util/check.h"

namespace rcm {
namespace {

constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
const cv::Scalar kBackground(32, 32, 32);
const cv::Scalar kText(235, 235, 235);
const cv::Scalar kDim(160, 160, 160);
const cv::Scalar kKeypoint(255, 170, 60);
const cv::Scalar kInlier(80, 220, 60);   // green (BGR)
const cv::Scalar kOutlier(60, 60, 235);  // red

struct TextStyle {
  double scale;
  int thickness;
  int line_height;
  int pad;
};

// One banner item: text, or a confidence legend when `legend` is set.
struct Item {
  std::string text;
  cv::Scalar color;
  bool legend = false;
};

int TextWidth(const std::string& text, const TextStyle& s) {
  int base = 0;
  return cv::getTextSize(text, kFont, s.scale, s.thickness, &base).width;
}

// A legend is "<text> [red .. green] 1".
int BarWidth(const TextStyle& s) { return 6 * s.line_height; }

int ItemWidth(const Item& item, const TextStyle& s) {
  const int text_w = TextWidth(item.text, s);
  return item.legend ? text_w + BarWidth(s) + s.line_height + TextWidth("1", s) : text_w;
}

// Lays the items out left to right, wrapping at `width`; draws them when
// `canvas` is given. Returns the banner height.
int LayoutBanner(const std::vector<Item>& items, int width, const TextStyle& s, cv::Mat* canvas) {
  const int spacing = 2 * s.line_height;
  int x = s.pad, row = 0;
  for (const Item& item : items) {
    const int w = ItemWidth(item, s);
    if (x > s.pad && x + w > width - s.pad) {
      x = s.pad;
      ++row;
    }
    if (canvas != nullptr) {
      const int baseline = s.pad + row * (s.line_height + s.pad) + s.line_height;
      cv::putText(*canvas, item.text, {x, baseline}, kFont, s.scale, item.color, s.thickness,
                  cv::LINE_AA);
      if (item.legend) {
        const int bar_x = x + TextWidth(item.text, s) + s.line_height / 2;
        const int bar_w = BarWidth(s);
        const int top = baseline - s.line_height * 3 / 4, bottom = baseline;
        for (int i = 0; i < bar_w; ++i) {
          cv::line(*canvas, {bar_x + i, top}, {bar_x + i, bottom},
                   ConfidenceColor(static_cast<float>(i) / (bar_w - 1)), 1);
        }
        cv::rectangle(*canvas, {bar_x - 1, top - 1}, {bar_x + bar_w, bottom + 1}, kDim, 1);
        cv::putText(*canvas, "1", {bar_x + bar_w + s.line_height / 2, baseline}, kFont, s.scale,
                    item.color, s.thickness, cv::LINE_AA);
      }
    }
    x += w + spacing;
  }
  return s.pad + (row + 1) * (s.line_height + s.pad);
}

std::string Count(std::size_t n, const char* singular, const char* plural) {
  return std::to_string(n) + " " + (n == 1 ? singular : plural);
}

bool Finite(const Point2f& p) { return std::isfinite(p.x) && std::isfinite(p.y); }

}  // namespace

void DrawMatchesOptions::Check() const {
  if (max_lines < 0) RCM_THROW("DrawMatchesOptions.max_lines must be >= 0, got ", max_lines);
  if (!(line_opacity >= 0.0 && line_opacity <= 1.0)) {
    RCM_THROW("DrawMatchesOptions.line_opacity must be in [0, 1], got ", line_opacity);
  }
  if (gap < 0) RCM_THROW("DrawMatchesOptions.gap must be >= 0, got ", gap);
  if (max_width != 0 && max_width < 64) {
    RCM_THROW("DrawMatchesOptions.max_width must be 0 (no limit) or >= 64, got ", max_width);
  }
}

cv::Scalar ConfidenceColor(float confidence) {
  const float c = std::isfinite(confidence) ? std::clamp(confidence, 0.f, 1.f) : 0.f;
  const double green = 255.0 * std::min(1.f, 2.f * c);
  const double red = 255.0 * std::min(1.f, 2.f * (1.f - c));
  return cv::Scalar(0, green, red);
}

cv::Mat DrawMatches(const cv::Mat& image0, const cv::Mat& image1, const Matches& matches,
                    const DrawMatchesOptions& options) {
  options.Check();
  RCM_CHECK(!image0.empty(), "DrawMatches: image 0 is empty");
  RCM_CHECK(!image1.empty(), "DrawMatches: image 1 is empty");
  RCM_CHECK(matches.points1.size() == matches.size() && matches.confidence.size() == matches.size(),
            "DrawMatches: matches have ", matches.size(), " points0, ", matches.points1.size(),
            " points1 and ", matches.confidence.size(), " confidences");
  const auto background = [&](const cv::Mat& image) {
    if (!options.gray_background) return ToBgr(image);
    cv::Mat gray = ToGray(image), out;
    gray.convertTo(gray, CV_8U, 0.7, 15.0);  // a little darker, never black
    cv::cvtColor(gray, out, cv::COLOR_GRAY2BGR);
    return out;
  };
  cv::Mat bgr0 = background(image0), bgr1 = background(image1);

  // Shrink both images by one factor when the picture would be too wide.
  const int full_width = bgr0.cols + options.gap + bgr1.cols;
  double scale = 1.0;
  if (options.max_width > 0 && full_width > options.max_width) {
    scale = static_cast<double>(options.max_width - options.gap) / (bgr0.cols + bgr1.cols);
    const auto shrink = [scale](const cv::Mat& m) {
      cv::Mat out;
      cv::resize(m, out,
                 cv::Size(std::max(1, static_cast<int>(std::lround(m.cols * scale))),
                          std::max(1, static_cast<int>(std::lround(m.rows * scale)))),
                 0, 0, cv::INTER_AREA);
      return out;
    };
    bgr0 = shrink(bgr0);
    bgr1 = shrink(bgr1);
  }
  const double sx0 = static_cast<double>(bgr0.cols) / image0.cols;
  const double sy0 = static_cast<double>(bgr0.rows) / image0.rows;
  const double sx1 = static_cast<double>(bgr1.cols) / image1.cols;
  const double sy1 = static_cast<double>(bgr1.rows) / image1.rows;
  const int width = bgr0.cols + options.gap + bgr1.cols;
  const int offset1 = bgr0.cols + options.gap;

  // Banner text, sized to the picture.
  TextStyle style;
  style.scale = std::clamp(width / 2000.0, 0.4, 1.2);
  style.thickness = style.scale >= 0.8 ? 2 : 1;
  int base = 0;
  style.line_height = cv::getTextSize("Ag", kFont, style.scale, style.thickness, &base).height + 2;
  style.pad = std::max(4, style.line_height / 2);

  const bool by_inliers = !options.inliers.empty();
  RCM_CHECK(!by_inliers || options.inliers.size() == matches.size(), "DrawMatches: ",
            options.inliers.size(), " inlier flags for ", matches.size(), " matches");
  std::size_t num_inliers = 0;
  for (char c : options.inliers) num_inliers += c ? 1 : 0;
  // By inliers, the lines drawn are the inliers' (the others are red points).
  std::vector<std::size_t> order;
  for (std::size_t i = 0; i < matches.size(); ++i) {
    if (!by_inliers || options.inliers[i]) order.push_back(i);
  }
  if (options.max_lines > 0 && order.size() > static_cast<std::size_t>(options.max_lines)) {
    std::vector<std::size_t> subset(options.max_lines);
    for (std::size_t i = 0; i < subset.size(); ++i) {
      subset[i] = order[i * order.size() / subset.size()];
    }
    order = std::move(subset);
  }
  // Most confident drawn last, on top.
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return matches.confidence[a] < matches.confidence[b];
  });

  std::vector<Item> items;
  items.push_back({options.title.empty() ? std::string("matches") : options.title, kText});
  std::string count = Count(matches.size(), "match", "matches");
  const std::size_t candidates = by_inliers ? num_inliers : matches.size();
  if (order.size() < candidates) {
    count += " (" + std::to_string(order.size()) + (by_inliers ? " inlier lines" : "") + " drawn)";
  }
  items.push_back({count, kText});
  if (by_inliers) {
    std::string fit = Count(num_inliers, "inlier", "inliers");
    if (!options.inlier_model.empty()) fit += " (" + options.inlier_model + ")";
    items.push_back({fit, kInlier});
    items.push_back({Count(matches.size() - num_inliers, "other", "others"), kOutlier});
  }
  items.push_back(
      {Count(matches.source_keypoints.size(), "source keypoint", "source keypoints"), kDim});
  items.push_back({std::string("switched: ") + (matches.switched ? "yes (source: image 1)" : "no"),
                   matches.switched ? cv::Scalar(80, 200, 255) : kDim});
  if (!by_inliers) items.push_back({"confidence 0", kDim, /*legend=*/true});
  const int banner = LayoutBanner(items, width, style, nullptr);

  const int height = banner + std::max(bgr0.rows, bgr1.rows);
  cv::Mat canvas(height, width, CV_8UC3, kBackground);
  bgr0.copyTo(canvas(cv::Rect(0, banner, bgr0.cols, bgr0.rows)));
  bgr1.copyTo(canvas(cv::Rect(offset1, banner, bgr1.cols, bgr1.rows)));
  LayoutBanner(items, width, style, &canvas);

  // Caller pixels -> canvas pixels (pixel centres kept), at 1/16 px precision.
  constexpr int kShift = 4;
  const auto to_canvas = [&](const Point2f& p, int image) {
    const double sx = image == 0 ? sx0 : sx1, sy = image == 0 ? sy0 : sy1;
    const double x = (p.x + 0.5) * sx - 0.5 + (image == 0 ? 0 : offset1);
    const double y = (p.y + 0.5) * sy - 0.5 + banner;
    return cv::Point(static_cast<int>(std::lround(x * (1 << kShift))),
                     static_cast<int>(std::lround(y * (1 << kShift))));
  };
  const int radius = std::max(2, static_cast<int>(std::lround(width / 700.0)));

  if (options.draw_keypoints) {
    const int source = matches.switched ? 1 : 0;
    for (const Point2f& p : matches.source_keypoints) {
      if (Finite(p)) {
        cv::circle(canvas, to_canvas(p, source), (radius - 1) << kShift, kKeypoint, -1, cv::LINE_AA,
                   kShift);
      }
    }
  }
  const auto color_of = [&](std::size_t i) {
    if (!by_inliers) return ConfidenceColor(matches.confidence[i]);
    return options.inliers[i] ? kInlier : kOutlier;
  };
  if (by_inliers) {  // the others first, underneath: red end points only
    for (std::size_t i = 0; i < matches.size(); ++i) {
      if (options.inliers[i] || !Finite(matches.points0[i]) || !Finite(matches.points1[i])) {
        continue;
      }
      cv::circle(canvas, to_canvas(matches.points0[i], 0), radius << kShift, kOutlier, -1,
                 cv::LINE_AA, kShift);
      cv::circle(canvas, to_canvas(matches.points1[i], 1), radius << kShift, kOutlier, -1,
                 cv::LINE_AA, kShift);
    }
  }
  if (options.draw_lines && !order.empty()) {
    cv::Mat overlay = canvas.clone();
    for (std::size_t i : order) {
      if (!Finite(matches.points0[i]) || !Finite(matches.points1[i])) continue;
      cv::line(overlay, to_canvas(matches.points0[i], 0), to_canvas(matches.points1[i], 1),
               color_of(i), 1, cv::LINE_AA, kShift);
    }
    cv::addWeighted(overlay, options.line_opacity, canvas, 1.0 - options.line_opacity, 0.0, canvas);
  }
  for (std::size_t i : order) {
    if (!Finite(matches.points0[i]) || !Finite(matches.points1[i])) continue;
    const cv::Scalar color = color_of(i);
    cv::circle(canvas, to_canvas(matches.points0[i], 0), radius << kShift, color, -1, cv::LINE_AA,
               kShift);
    cv::circle(canvas, to_canvas(matches.points1[i], 1), radius << kShift, color, -1, cv::LINE_AA,
               kShift);
  }
  return canvas;
}

}  // namespace rcm
