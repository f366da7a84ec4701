#include "rcm/matching/overlap_zoom.h"

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "rcm/matching/multi_pass.h"
#include "rcm/util/check.h"

namespace rcm {
namespace {

// A crop enlarged by less than this gains too little to be worth a pass.
constexpr double kMinZoom = 1.2;
// Smallest crop side (px) worth enlarging.
constexpr int kMinCropSide = 16;

// The determinant of the points' 2x2 covariance (the square of the area
// they spread over, up to a constant).
double SpreadDeterminant(const std::vector<cv::Point2d>& points) {
  const double n = static_cast<double>(points.size());
  double mx = 0, my = 0;
  for (const cv::Point2d& p : points) mx += p.x, my += p.y;
  mx /= n, my /= n;
  double xx = 0, yy = 0, xy = 0;
  for (const cv::Point2d& p : points) {
    xx += (p.x - mx) * (p.x - mx), yy += (p.y - my) * (p.y - my), xy += (p.x - mx) * (p.y - my);
  }
  return (xx * yy - xy * xy) / (n * n);
}

}  // namespace

void OverlapZoomOptions::Check() const {
  RCM_CHECK(gap == 0.0 || (std::isfinite(gap) && gap > 1.0),
            "overlap zoom gap must be 0 (off) or > 1, got ", gap);
  RCM_CHECK(std::isfinite(margin) && margin >= 0, "overlap zoom margin must be >= 0, got ", margin);
  RCM_CHECK(std::isfinite(margin_px) && margin_px >= 0,
            "overlap zoom margin_px must be >= 0, got ", margin_px);
  RCM_CHECK(min_inliers >= 8, "overlap zoom min_inliers must be >= 8, got ", min_inliers);
  RCM_CHECK(std::isfinite(min_inlier_share) && min_inlier_share >= 0,
            "overlap zoom min_inlier_share must be >= 0, got ", min_inlier_share);
  RCM_CHECK(std::isfinite(inlier_threshold) && inlier_threshold > 0,
            "overlap zoom inlier threshold must be > 0, got ", inlier_threshold);
  RCM_CHECK(resize_long_side == 0 || resize_long_side >= 32,
            "overlap zoom resize_long_side must be 0 or >= 32, got ", resize_long_side);
  RCM_CHECK(resize_stride >= 1, "overlap zoom resize_stride must be >= 1, got ", resize_stride);
}

Matches MatchWithOverlapZoom(Matcher& matcher, const cv::Mat& image0, const cv::Mat& image1,
                             const OverlapZoomOptions& options, OverlapZoomTrace* trace) {
  options.Check();
  RCM_CHECK(!image0.empty() && !image1.empty(), "overlap zoom: an image is empty");
  if (options.resize_long_side > 0) {
    double sx0 = 1, sy0 = 1, sx1 = 1, sy1 = 1;
    const int n = options.resize_long_side, stride = options.resize_stride;
    const cv::Mat r0 = ResizeLongSide(image0, n, stride, &sx0, &sy0);
    const cv::Mat r1 = ResizeLongSide(image1, n, stride, &sx1, &sy1);
    OverlapZoomOptions inner = options;
    inner.resize_long_side = 0;
    Matches m = MatchWithOverlapZoom(matcher, r0, r1, inner, trace);
    MapMatchesBack(m, sx0, sy0, sx1, sy1);
    return m;
  }
  OverlapZoomTrace t;
  Matches first = matcher.Match(image0, image1);
  const cv::Size target_size = first.switched ? image0.size() : image1.size();
  if (!PlanOverlapZoom(first, target_size, options, &t)) {
    if (trace != nullptr) *trace = t;
    return first;
  }
  return RunOverlapZoom(matcher, image0, image1, std::move(first), options, t, trace);
}

bool PlanOverlapZoom(const Matches& first, cv::Size target_size, const OverlapZoomOptions& options,
                     OverlapZoomTrace* trace) {
  RCM_CHECK(trace != nullptr, "PlanOverlapZoom needs a trace");
  OverlapZoomTrace& t = *trace;
  t = OverlapZoomTrace();
  if (options.gap <= 0) return false;
  const MatchPoints inliers = EpipolarInlierPoints(first, options.inlier_threshold);
  t.first_inliers = static_cast<int>(inliers.points0.size());
  if (t.first_inliers < 8) return false;

  // The target is the image that is not the source (RCM: the view switcher's pick).
  const bool target0 = first.switched;
  const std::vector<cv::Point2d>& source = target0 ? inliers.points1 : inliers.points0;
  const std::vector<cv::Point2d>& target = target0 ? inliers.points0 : inliers.points1;
  const double ds = SpreadDeterminant(source), dt = SpreadDeterminant(target);
  if (!(ds > 0 && dt > 0)) return false;
  t.gap = std::pow(ds / dt, 0.25);
  if (!(t.gap >= options.gap)) return false;

  double x_min = target[0].x, x_max = x_min, y_min = target[0].y, y_max = y_min;
  for (const cv::Point2d& p : target) {
    x_min = std::min(x_min, p.x), x_max = std::max(x_max, p.x);
    y_min = std::min(y_min, p.y), y_max = std::max(y_max, p.y);
  }
  const double gx = options.margin * (x_max - x_min) + options.margin_px;
  const double gy = options.margin * (y_max - y_min) + options.margin_px;
  const int x0 = std::max(0, static_cast<int>(std::floor(x_min - gx)));
  const int y0 = std::max(0, static_cast<int>(std::floor(y_min - gy)));
  const int x1 = std::min(target_size.width, static_cast<int>(std::ceil(x_max + gx)) + 1);
  const int y1 = std::min(target_size.height, static_cast<int>(std::ceil(y_max + gy)) + 1);
  if (x1 - x0 < kMinCropSide || y1 - y0 < kMinCropSide) return false;
  t.crop = cv::Rect(x0, y0, x1 - x0, y1 - y0);
  // Towards the source's scale, but never past the target's own size.
  t.zoom = std::min({t.gap, static_cast<double>(target_size.width) / t.crop.width,
                     static_cast<double>(target_size.height) / t.crop.height});
  return t.zoom >= kMinZoom;
}

Matches RunOverlapZoom(Matcher& matcher, const cv::Mat& image0, const cv::Mat& image1,
                       Matches first, const OverlapZoomOptions& options,
                       const OverlapZoomTrace& plan, OverlapZoomTrace* trace) {
  OverlapZoomTrace t = plan;
  const bool target0 = first.switched;
  const cv::Mat& image = target0 ? image0 : image1;
  RCM_CHECK(!image0.empty() && !image1.empty(), "overlap zoom: an image is empty");
  RCM_CHECK((t.crop & cv::Rect(0, 0, image.cols, image.rows)) == t.crop && t.crop.area() > 0,
            "overlap zoom: the crop ", t.crop, " does not lie in the target of ", image.cols, "x",
            image.rows);
  double sx = 1, sy = 1;
  const cv::Mat enlarged = ResizeByFactor(image(t.crop), 1.0 / t.zoom, &sx, &sy);
  // The first pass's source stays the source (its switcher, shown the crop
  // at about the source's scale, would often pick the blurred crop).
  Matches zoomed = matcher.MatchWithSource0(target0 ? image1 : image0, enlarged);
  t.zoomed = true;
  MapPointsBack(zoomed.points1, sx, sy, t.crop.x, t.crop.y);
  if (target0) {
    std::swap(zoomed.points0, zoomed.points1);
    zoomed.switched = true;
  }
  t.zoom_matches = static_cast<int>(zoomed.size());
  t.zoom_inliers = EpipolarInliers(zoomed, options.inlier_threshold);
  t.kept = t.zoom_inliers >= options.min_inliers &&
           t.zoom_inliers >= options.min_inlier_share * t.first_inliers;
  zoomed.zoom = t.zoom;
  if (trace != nullptr) *trace = t;
  return t.kept ? std::move(zoomed) : std::move(first);
}

std::unique_ptr<Matcher> CreateOverlapZoomMatcher(std::unique_ptr<Matcher> inner,
                                                  OverlapZoomOptions options) {
  options.Check();
  return std::make_unique<MultiPassMatcher>(
      std::move(inner), [options](Matcher& m, const cv::Mat& image0, const cv::Mat& image1) {
        return MatchWithOverlapZoom(m, image0, image1, options);
      },
      "overlap zoom");
}

}  // namespace rcm
