// A robust two-view model fitted to matches: RANSAC's homography or
// fundamental matrix and its inliers (rcm match --viz, rcm serve's answers).
#pragma once

#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "rcm/matching/matches.h"

namespace rcm {

enum class GeometryModel {
  kNone,         // no fit
  kHomography,   // planar scenes, or a camera that only turns
  kFundamental,  // any scene
};

// "none", "homography", "fundamental".
std::string GeometryModelName(GeometryModel model);
// The model GeometryModelName gives `name`; std::nullopt for any other name
// (the caller names the flag or field that was wrong).
std::optional<GeometryModel> FindGeometryModel(const std::string& name);

struct MatchModelFit {
  // False when there are too few matches or no model was found.
  bool success = false;
  // H (points1 ~ H points0) or F (x1^T F x0 = 0); identity / zero when !success.
  cv::Matx33d matrix = cv::Matx33d::eye();
  // One per match, 1 for an inlier; all 0 when !success.
  std::vector<char> inliers;
  int num_inliers = 0;
};

// RANSAC (rcm/geometry: EstimateHomography / EstimateFundamental, seed 0) with
// an inlier threshold of `threshold` px. kNone and empty matches give an
// unsuccessful fit with no inliers. Throws rcm::Error on a threshold that is
// not > 0.
MatchModelFit FitMatchModel(const Matches& matches, GeometryModel model, double threshold);

}  // namespace rcm
