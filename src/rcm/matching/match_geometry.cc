#include "rcm/matching/match_geometry.h"

#include "rcm/geometry/epipolar.h"
#include "rcm/geometry/homography.h"
#include "rcm/util/check.h"

namespace rcm {

MatchModelFit FitMatchModel(const Matches& matches, MatchModel model, double threshold) {
  RCM_CHECK(threshold > 0, "the model's inlier threshold must be > 0 px, got ", threshold);
  std::vector<cv::Point2d> p0, p1;
  p0.reserve(matches.size());
  p1.reserve(matches.size());
  for (std::size_t i = 0; i < matches.size(); ++i) {
    p0.emplace_back(matches.points0[i].x, matches.points0[i].y);
    p1.emplace_back(matches.points1[i].x, matches.points1[i].y);
  }
  MatchModelFit fit;
  if (model == MatchModel::kHomography) {
    HomographyOptions o;
    o.ransac.threshold = threshold;
    const HomographyResult r = EstimateHomography(p0, p1, o);
    fit.success = r.success;
    fit.matrix = r.H;
    fit.inliers = r.inliers;
  } else {
    FundamentalOptions o;
    o.ransac.threshold = threshold;
    const FundamentalResult r = EstimateFundamental(p0, p1, o);
    fit.success = r.success;
    fit.matrix = r.F;
    fit.inliers = r.inliers;
  }
  if (!fit.success || fit.inliers.size() != matches.size()) {
    fit.success = false;
    fit.inliers.assign(matches.size(), 0);
  }
  for (char c : fit.inliers) fit.num_inliers += c ? 1 : 0;
  return fit;
}

}  // namespace rcm
