// What the multi-pass matchers (scale_search.h, overlap_zoom.h,
// rotation_search.h) share: their wrapper behind the Matcher interface, the
// resizes of a pass's images, mapping its points back, and the epipolar
// inliers that score a pass.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

#include "rcm/matching/match_points.h"
#include "rcm/matching/matcher.h"
#include "rcm/matching/matches.h"

namespace rcm {

// A matcher behind the Matcher interface whose every Match runs a pass over
// it (`pass(inner, image0, image1)`): what CreateScaleSearchMatcher,
// CreateOverlapZoomMatcher and CreateRotationSearchMatcher return. Its name
// is the inner matcher's. Throws rcm::Error "<what> needs a matcher" when
// `inner` is null.
class MultiPassMatcher : public Matcher {
 public:
  using Pass = std::function<Matches(Matcher& inner, const cv::Mat& image0, const cv::Mat& image1)>;
  MultiPassMatcher(std::unique_ptr<Matcher> inner, Pass pass, const char* what);
  Matches Match(const cv::Mat& image0, const cv::Mat& image1) override {
    return pass_(*inner_, image0, image1);
  }
  std::string Name() const override { return inner_->Name(); }

 private:
  std::unique_ptr<Matcher> inner_;
  Pass pass_;
};

// Resizes `image` by 1 / `factor` (area interpolation when shrinking,
// bilinear when enlarging); *scale_x, *scale_y receive the per-axis factors
// that map its pixels back: x = (x' + 0.5)·s − 0.5.
cv::Mat ResizeByFactor(const cv::Mat& image, double factor, double* scale_x, double* scale_y);

// The factor that brings the long side of `image` to `long_side` (1: kept).
double LongSideFactor(const cv::Mat& image, int long_side);

// `image` resized so that its long side is about `long_side`, each side
// rounded to a multiple of `stride` (at least `stride`): the size RCM's own
// resize gives (PrepareImage in rcm_matcher.cc calls this), the same interpolation,
// so that a matcher handed the result without a resize of its own sees what
// it would have made itself. *scale_x, *scale_y as in ResizeByFactor.
cv::Mat ResizeLongSide(const cv::Mat& image, int long_side, int stride, double* scale_x,
                       double* scale_y);

// Maps points of a resized (and cropped) image back: x = (x' + 0.5)·sx − 0.5 + dx.
void MapPointsBack(std::vector<Point2f>& points, double sx, double sy, double dx = 0.0,
                   double dy = 0.0);

// All of `m`'s points (points0, points1, and the source keypoints, in image 1
// when m.switched) mapped back from images resized by (sx0, sy0) and (sx1, sy1).
void MapMatchesBack(Matches& m, double sx0, double sy0, double sx1, double sy1);

// The finite matches of `m` that are inliers of one fundamental matrix
// (RANSAC, `threshold` px); empty below 8 finite matches or without a model.
MatchPoints EpipolarInlierPoints(const Matches& m, double threshold);

// Their number.
inline int EpipolarInliers(const Matches& m, double threshold) {
  return static_cast<int>(EpipolarInlierPoints(m, threshold).points0.size());
}

}  // namespace rcm
