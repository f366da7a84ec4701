#include "rcm/matching/multi_pass.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include <opencv2/imgproc.hpp>

#include "rcm/geometry/epipolar.h"
#include "rcm/util/check.h"

namespace rcm {

MultiPassMatcher::MultiPassMatcher(std::unique_ptr<Matcher> inner, Pass pass, const char* what)
    : inner_(std::move(inner)), pass_(std::move(pass)) {
  RCM_CHECK(inner_ != nullptr, what, " needs a matcher");
}

cv::Mat ResizeByFactor(const cv::Mat& image, double factor, double* scale_x, double* scale_y) {
  const int w = std::max(1, static_cast<int>(std::lround(image.cols / factor)));
  const int h = std::max(1, static_cast<int>(std::lround(image.rows / factor)));
  *scale_x = static_cast<double>(image.cols) / w;
  *scale_y = static_cast<double>(image.rows) / h;
  if (w == image.cols && h == image.rows) return image;
  cv::Mat out;
  cv::resize(image, out, cv::Size(w, h), 0, 0, factor > 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
  return out;
}

double LongSideFactor(const cv::Mat& image, int long_side) {
  if (long_side <= 0) return 1.0;
  return static_cast<double>(std::max(image.cols, image.rows)) / long_side;
}

cv::Mat ResizeLongSide(const cv::Mat& image, int long_side, int stride, double* scale_x,
                       double* scale_y) {
  const double s = static_cast<double>(long_side) / std::max(image.rows, image.cols);
  const auto side = [&](int n) {
    return std::max(stride, static_cast<int>(std::lround(n * s / stride)) * stride);
  };
  const int w = side(image.cols), h = side(image.rows);
  *scale_x = static_cast<double>(image.cols) / w;
  *scale_y = static_cast<double>(image.rows) / h;
  if (w == image.cols && h == image.rows) return image;
  cv::Mat out;
  cv::resize(image, out, cv::Size(w, h), 0, 0, s < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
  return out;
}

void MapPointsBack(std::vector<Point2f>& points, double sx, double sy, double dx, double dy) {
  for (Point2f& p : points) {
    p.x = static_cast<float>((p.x + 0.5) * sx - 0.5 + dx);
    p.y = static_cast<float>((p.y + 0.5) * sy - 0.5 + dy);
  }
}

void MapMatchesBack(Matches& m, double sx0, double sy0, double sx1, double sy1) {
  MapPointsBack(m.points0, sx0, sy0);
  MapPointsBack(m.points1, sx1, sy1);
  m.switched ? MapPointsBack(m.source_keypoints, sx1, sy1)
             : MapPointsBack(m.source_keypoints, sx0, sy0);
}

MatchPoints EpipolarInlierPoints(const Matches& m, double threshold) {
  const MatchPoints p = FiniteMatchPoints(m);
  MatchPoints out;
  if (p.points0.size() < 8) return out;
  FundamentalOptions o;
  o.ransac.threshold = threshold;
  const FundamentalResult f = EstimateFundamental(p.points0, p.points1, o);
  if (!f.success) return out;
  for (std::size_t i = 0; i < f.inliers.size(); ++i) {
    if (!f.inliers[i]) continue;
    out.points0.push_back(p.points0[i]);
    out.points1.push_back(p.points1[i]);
  }
  return out;
}

}  // namespace rcm
