// Robust homography estimation and the errors the homography benchmark
// reports (corner error, per-match reprojection error).
#pragma once

#include <vector>

#include <opencv2/core.hpp>

#include "rcm/geometry/ransac.h"

namespace rcm {

struct HomographyOptions {
  // cv::findHomography's settings: RANSAC with a 3 px reprojection threshold
  // (the paper's), OpenCV's default confidence and iteration cap.
  RansacOptions ransac = {RobustMethod::kRansac, /*threshold=*/3.0, /*confidence=*/0.995,
                          /*max_iterations=*/2000, /*seed=*/0};

  // Throws rcm::Error naming the first bad field.
  void Check() const { ransac.Check(); }
};

struct HomographyResult {
  // False when there were fewer than 4 correspondences or no model was found.
  bool success = false;
  // Maps points0 to points1 (H(2,2) = 1); identity when !success.
  cv::Matx33d H = cv::Matx33d::eye();
  // Per correspondence: 1 for an inlier of H (empty when !success).
  std::vector<char> inliers;
  int num_inliers = 0;
};

// Estimates H with points1 ~ H * points0 by cv::findHomography, after
// cv::setRNGSeed(options.ransac.seed). Degenerate input (fewer than 4 points,
// collinear points) gives success = false, not an error. Throws rcm::Error
// when the two lists differ in length, a point is not finite, or the options
// fail Check().
HomographyResult EstimateHomography(const std::vector<cv::Point2d>& points0,
                                    const std::vector<cv::Point2d>& points1,
                                    const HomographyOptions& options = {});

// H * (x, y, 1), dehomogenised. Points that map to infinity give (inf, inf).
cv::Point2d WarpPoint(const cv::Matx33d& H, const cv::Point2d& point);

// The four corners of a width x height image in OpenCV's pixel convention:
// (0, 0), (w-1, 0), (w-1, h-1), (0, h-1).
std::vector<cv::Point2d> ImageCorners(int width, int height);

// Mean over the four corners of image 1 (ImageCorners(width, height)) of the
// distance between their warps by H_gt and by H_est, in pixels of image 2
// (the homography accuracy of SuperPoint / LoFTR / RCM). Infinite when a
// corner warps to infinity. Throws rcm::Error when width or height is < 1.
double CornerError(const cv::Matx33d& H_gt, const cv::Matx33d& H_est, int width, int height);

// Per match i: || WarpPoint(H, points0[i]) - points1[i] || in pixels (the
// error behind MMA, D2-Net's protocol). Throws rcm::Error when the lists
// differ in length.
std::vector<double> ReprojectionErrors(const std::vector<cv::Point2d>& points0,
                                       const std::vector<cv::Point2d>& points1,
                                       const cv::Matx33d& H);

}  // namespace rcm
