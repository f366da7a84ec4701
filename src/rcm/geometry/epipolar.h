// Two-view epipolar geometry: robust fundamental and essential matrix
// estimation, relative pose recovery, and the epipolar errors the pose
// benchmark reports.
#pragma once

#include <vector>

#include <opencv2/core.hpp>

#include "rcm/geometry/ransac.h"

namespace rcm {

// --- Fundamental matrix -----------------------------------------------------

struct FundamentalOptions {
  // cv::findFundamentalMat's settings: threshold = distance to the epipolar
  // line in pixels; OpenCV's defaults.
  RansacOptions ransac = {RobustMethod::kRansac, /*threshold=*/3.0, /*confidence=*/0.99,
                          /*max_iterations=*/1000, /*seed=*/0};

  // Throws rcm::Error naming the first bad field.
  void Check() const { ransac.Check(); }
};

struct FundamentalResult {
  // False when there were fewer than 8 correspondences or no model was found.
  bool success = false;
  // x1^T F x0 = 0 for pixels x0 of image 0 and x1 of image 1; zero when !success.
  cv::Matx33d F = cv::Matx33d::zeros();
  // Per correspondence: 1 for an inlier (empty when !success).
  std::vector<char> inliers;
  int num_inliers = 0;
};

// cv::findFundamentalMat after cv::setRNGSeed(options.ransac.seed). Degenerate
// input gives success = false. Throws rcm::Error when the lists differ in
// length, a point is not finite, or the options fail Check().
FundamentalResult EstimateFundamental(const std::vector<cv::Point2d>& points0,
                                      const std::vector<cv::Point2d>& points1,
                                      const FundamentalOptions& options = {});

// --- Essential matrix and relative pose ------------------------------------

struct RelativePoseOptions {
  // cv::findEssentialMat's settings, the SuperGlue / LoFTR / RCM protocol:
  // RANSAC on normalised points with threshold = ransac.threshold pixels
  // divided by the mean focal length (K0(0,0) + K1(1,1)) / 2, confidence
  // 0.99999. max_iterations is OpenCV's default.
  RansacOptions ransac = {RobustMethod::kRansac, /*threshold=*/0.5, /*confidence=*/0.99999,
                          /*max_iterations=*/1000, /*seed=*/0};

  // Throws rcm::Error naming the first bad field.
  void Check() const { ransac.Check(); }
};

struct EssentialResult {
  // False when there were fewer than 5 correspondences or no model was found.
  bool success = false;
  // The candidate matrices (x1n^T E x0n = 0 in normalised coordinates):
  // cv::findEssentialMat may return several stacked 3x3 solutions.
  std::vector<cv::Matx33d> candidates;
  // Per correspondence: 1 for a RANSAC inlier (empty when !success).
  std::vector<char> inliers;
  int num_inliers = 0;
};

struct RelativePoseResult {
  // False when the essential matrix could not be estimated or no candidate
  // has a point in front of both cameras.
  bool success = false;
  // The chosen essential matrix (normalised coordinates).
  cv::Matx33d E = cv::Matx33d::zeros();
  // Camera 0 to camera 1: X1 = R X0 + t, with |t| = 1 (scale is unknown).
  cv::Matx33d R = cv::Matx33d::eye();
  cv::Vec3d t = cv::Vec3d(0, 0, 0);
  // Per correspondence: 1 when a RANSAC inlier of E that triangulates in
  // front of both cameras for (R, t) (empty when !success).
  std::vector<char> inliers;
  int num_inliers = 0;
};

// Estimates E from pixel correspondences and camera matrices (normalising the
// points with K0 and K1 first) by cv::findEssentialMat after
// cv::setRNGSeed(options.ransac.seed). Throws rcm::Error on mismatched or
// non-finite input, a bad camera matrix, or options that fail Check().
EssentialResult EstimateEssential(const std::vector<cv::Point2d>& points0,
                                  const std::vector<cv::Point2d>& points1, const cv::Matx33d& K0,
                                  const cv::Matx33d& K1, const RelativePoseOptions& options = {});

// EstimateEssential, then cv::recoverPose (cheirality check, distance
// threshold 1e9) on each candidate; the candidate with the most points in
// front of both cameras wins (SuperGlue's estimate_pose). Fewer than 5 points
// gives success = false. Same errors as EstimateEssential.
RelativePoseResult EstimateRelativePose(const std::vector<cv::Point2d>& points0,
                                        const std::vector<cv::Point2d>& points1,
                                        const cv::Matx33d& K0, const cv::Matx33d& K1,
                                        const RelativePoseOptions& options = {});

// --- Epipolar errors -------------------------------------------------------

// K^-1 (x, y, 1), dehomogenised: normalised image coordinates. Throws
// rcm::Error when K is not a camera matrix (positive focal lengths, last row
// 0 0 1).
std::vector<cv::Point2d> NormalizePoints(const std::vector<cv::Point2d>& points,
                                         const cv::Matx33d& K);

// [t]x R, the essential matrix of the relative pose X1 = R X0 + t.
cv::Matx33d EssentialFromPose(const cv::Matx33d& R, const cv::Vec3d& t);

// K1^-T [t]x R K0^-1, the fundamental matrix for pixels of the two cameras.
cv::Matx33d FundamentalFromPose(const cv::Matx33d& K0, const cv::Matx33d& K1,
                                const cv::Matx33d& R, const cv::Vec3d& t);

// The symmetric epipolar distance as SuperGlue computes it (a squared
// distance): with l1 = M x0 and l0 = M^T x1,
//   d = (x1^T M x0)^2 * (1 / (l1_x^2 + l1_y^2) + 1 / (l0_x^2 + l0_y^2)),
// i.e. the sum of the squared distances of x1 to l1 and of x0 to l0. M is E
// for normalised points (the pose benchmark's precision thresholds 1e-4 and
// 5e-4 apply to these) or F for pixels. Infinite where a line is degenerate.
// Throws rcm::Error when the lists differ in length.
std::vector<double> SymmetricEpipolarErrors(const std::vector<cv::Point2d>& points0,
                                            const std::vector<cv::Point2d>& points1,
                                            const cv::Matx33d& M);

// The Sampson distance (first-order geometric error, squared):
//   (x1^T M x0)^2 / (l1_x^2 + l1_y^2 + l0_x^2 + l0_y^2).
// Same conventions as SymmetricEpipolarErrors.
std::vector<double> SampsonErrors(const std::vector<cv::Point2d>& points0,
                                  const std::vector<cv::Point2d>& points1, const cv::Matx33d& M);

}  // namespace rcm
