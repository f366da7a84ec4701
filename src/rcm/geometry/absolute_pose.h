// Absolute pose (a calibrated camera from 2D–3D correspondences): P3P
// (OpenCV's solver, Gao et al. 2003) inside a locally optimised RANSAC
// (Chum et al. 2003) with MSAC scores (capped squared reprojection errors):
// every new best minimal model is refined on its inliers (Levenberg–Marquardt
// on the reprojection error) and re-scored, then the final model is refined
// on its inliers until its score stops improving. Seeded: the same input and
// seed give the same pose. Intrinsics are fixed (pinhole, no distortion).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace rcm {

// Pixel = (fx·X/Z + cx, fy·Y/Z + cy) for a point X in the camera's frame.
struct PinholeIntrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0;
};

struct AbsolutePoseOptions {
  // Inlier threshold: reprojection error in pixels. 4 px, not hloc's and
  // COLMAP's 12: on entry-P10 (1024 px) leave-one-out, 12 px let imprecise
  // matches into the refinement (RCM 4.6 cm median at 4 px against 7.6 at
  // 12 on the folds tried, SIFT 1.1 against 1.2; docs/localization.md).
  double max_reprojection_error = 4.0;
  // Iterations: at least min, at most max, stopping once a clean sample has
  // been drawn with `confidence`.
  int min_iterations = 100;
  int max_iterations = 10000;
  double confidence = 0.9999;
  // A pose needs at least this many inliers (and correspondences).
  int min_inliers = 12;
  // Seed of the sampling.
  uint64_t seed = 0;

  // Throws rcm::Error naming the first bad field.
  void Check() const;
};

struct AbsolutePoseResult {
  // False when there were too few correspondences or inliers: `failure`
  // says which, and R, t are the identity and zero.
  bool success = false;
  std::string failure;
  // World to camera: x = R·X + t.
  cv::Matx33d R = cv::Matx33d::eye();
  cv::Vec3d t = cv::Vec3d(0, 0, 0);
  // Per correspondence: 1 for an inlier of the final pose (empty when !success).
  std::vector<char> inliers;
  int num_inliers = 0;
  int iterations = 0;
};

// Throws rcm::Error when the lists differ in length, a value is not finite,
// the intrinsics are not positive focal lengths, or the options fail Check().
AbsolutePoseResult EstimateAbsolutePose(const std::vector<cv::Point2d>& points2d,
                                        const std::vector<cv::Point3d>& points3d,
                                        const PinholeIntrinsics& intrinsics,
                                        const AbsolutePoseOptions& options = {});

}  // namespace rcm
