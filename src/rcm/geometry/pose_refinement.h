// A query camera's pose refined on its 2D-3D inliers and, besides, on views
// whose poses are known (the map's images) through 2D-2D correspondences:
// each pair (a query pixel, a view pixel) must lie on its epipolar line. The
// pose minimises the robust sum of the inliers' squared reprojection errors
// and the pairs' squared Sampson distances, both in pixels and weighted
// alike, with the intrinsics of the query and the views fixed.
// Why: a map's triangulated points carry the error of the matches that made
// them (RCM's map points reproject at 0.87 px on entry-P10, SIFT's at 0.41;
// docs/localization.md), and PnP passes it into the pose; a query point
// aligned to a map keypoint's patch, with that map image's known pose, is a
// constraint free of that error. The epipolar constraints alone fix the pose
// poorly where the views' centres lie near one line through the query's (a
// facade walked along): the points keep that direction fixed.
// Levenberg-Marquardt with Cauchy weights, from a pose (PnP's); the pairs
// that take part are those within `max_error` of their epipolar lines, chosen
// again at each result until the choice stays.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "rcm/geometry/absolute_pose.h"

namespace rcm {

struct KnownViewRefinementOptions {
  // A 2D-2D pair takes part when its Sampson distance is within this (px).
  double max_error = 2.0;
  // The Cauchy loss's scale (px): a residual d weighs 1 / (1 + (d / scale)^2).
  double loss_scale = 1.0;
  // A view takes part with at least this many pairs within max_error.
  int min_view_pairs = 12;
  // Levenberg-Marquardt iterations per choice of pairs.
  int max_iterations = 50;

  // Throws rcm::Error naming the first bad field.
  void Check() const;
};

// A view with a known pose and its 2D-2D pairs with the query, both sides in
// pinhole pixels (undistorted; PinholeIntrinsics' convention).
struct KnownView {
  PinholeIntrinsics intrinsics;
  cv::Matx33d R = cv::Matx33d::eye();  // world to view: x = R·X + t
  cv::Vec3d t = cv::Vec3d(0, 0, 0);
  std::vector<cv::Point2d> query_points;
  std::vector<cv::Point2d> view_points;
};

struct KnownViewRefinementResult {
  // False when no view has min_view_pairs pairs within max_error
  // at the start, or only one does and no 2D-3D points are given (one view
  // leaves the scale free): `failure` says which; R, t are then the start.
  bool success = false;
  std::string failure;
  cv::Matx33d R = cv::Matx33d::eye();  // world to query camera
  cv::Vec3d t = cv::Vec3d(0, 0, 0);
  int views = 0;            // views that took part
  int pairs = 0;  // 2D-2D pairs that took part
  // Median Sampson distance of those pairs at the start and at the result (px).
  double initial_median_error = 0, final_median_error = 0;
  int iterations = 0;
};

// points2d/points3d: the query's 2D-3D inliers (pinhole pixels, world
// points), all of which take part; they may be empty. Throws rcm::Error
// when point lists differ in length, a value is not finite, intrinsics are
// not positive focal lengths, or the options fail Check().
KnownViewRefinementResult RefinePoseWithKnownViews(
    const cv::Matx33d& R, const cv::Vec3d& t, const PinholeIntrinsics& query_intrinsics,
    const std::vector<cv::Point2d>& points2d, const std::vector<cv::Point3d>& points3d,
    const std::vector<KnownView>& views, const KnownViewRefinementOptions& options = {});

}  // namespace rcm
