#include "rcm/matching/match_geometry.h"

#include "rcm/geometry/epipolar.h"
#include "rcm/geometry/homography.h"
#include "rcm/util/check.h"

namespace rcm {

std::string GeometryModelName(GeometryModel model) {
  switch (model) {
    case GeometryModel::kNone:
      return "none";
    case GeometryModel::kHomography:
      return "homography";
    case GeometryModel::kFundamental:
      return "fundamental";
  }
  RCM_THROW("invalid GeometryModel value ", static_cast<int>(model));
}

std::optional<GeometryModel> FindGeometryModel(const std::string& name) {
  for (GeometryModel m :
       {GeometryModel::kNone, GeometryModel::kHomography, GeometryModel::kFundamental}) {
    if (name == GeometryModelName(m)) return m;
  }
  return std::nullopt;
}

MatchModelFit FitMatchModel(const Matches& matches, GeometryModel model, double threshold) {
  RCM_CHECK(threshold > 0, "the model's inlier threshold must be > 0 px, got ", threshold);
  MatchModelFit fit;
  if (model == GeometryModel::kNone) return fit;
  std::vector<cv::Point2d> p0, p1;
  p0.reserve(matches.size());
  p1.reserve(matches.size());
  for (std::size_t i = 0; i < matches.size(); ++i) {
    p0.emplace_back(matches.points0[i].x, matches.points0[i].y);
    p1.emplace_back(matches.points1[i].x, matches.points1[i].y);
  }
  if (model == GeometryModel::kHomography) {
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
