#include "rcm/geometry/absolute_pose.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include <opencv2/calib3d.hpp>

#include "rcm/geometry/internal.h"
#include "rcm/util/check.h"

namespace rcm {

void AbsolutePoseOptions::Check() const {
  RCM_CHECK(max_reprojection_error > 0 && std::isfinite(max_reprojection_error),
            "max_reprojection_error must be > 0, got ", max_reprojection_error);
  RCM_CHECK(min_iterations >= 1 && max_iterations >= min_iterations,
            "iterations: need 1 <= min_iterations <= max_iterations, got ", min_iterations, " and ",
            max_iterations);
  RCM_CHECK(confidence > 0 && confidence < 1, "confidence must be in (0, 1), got ", confidence);
  RCM_CHECK(min_inliers >= 4, "min_inliers must be >= 4 (P3P needs a fourth point to choose), got ",
            min_inliers);
}

namespace {

struct Pose {
  cv::Matx33d R = cv::Matx33d::eye();
  cv::Vec3d t = cv::Vec3d(0, 0, 0);
};

Pose FromRvec(const cv::Mat& rvec, const cv::Mat& tvec) {
  Pose p;
  cv::Mat R;
  cv::Rodrigues(rvec, R);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) p.R(r, c) = R.at<double>(r, c);
    p.t[r] = tvec.at<double>(r);
  }
  return p;
}

// Squared reprojection error, infinite behind the camera.
double SquaredError(const Pose& p, const cv::Point3d& X, const cv::Point2d& x,
                    const PinholeIntrinsics& k) {
  const cv::Vec3d c = p.R * cv::Vec3d(X.x, X.y, X.z) + p.t;
  if (!(c[2] > 1e-9)) return std::numeric_limits<double>::infinity();
  const double u = k.fx * c[0] / c[2] + k.cx - x.x;
  const double v = k.fy * c[1] / c[2] + k.cy - x.y;
  return u * u + v * v;
}

// A pose's MSAC cost (Torr & Zisserman 2000): the squared reprojection error
// of each correspondence, capped at the threshold's square; lower is better.
// Counting inliers alone would let a coarse pose with one more inlier at the
// (loose) threshold beat its refinement, which fits every inlier better.
struct PoseScore {
  double cost = std::numeric_limits<double>::infinity();
  int inliers = 0;
};

PoseScore Score(const Pose& p, const std::vector<cv::Point2d>& x,
                const std::vector<cv::Point3d>& X, const PinholeIntrinsics& k, double threshold2,
                std::vector<char>* mask) {
  PoseScore s;
  s.cost = 0;
  if (mask) mask->assign(x.size(), 0);
  for (size_t i = 0; i < x.size(); ++i) {
    const double e2 = SquaredError(p, X[i], x[i], k);
    if (e2 <= threshold2) {
      ++s.inliers;
      s.cost += e2;
      if (mask) (*mask)[i] = 1;
    } else {
      s.cost += threshold2;
    }
  }
  return s;
}

// Levenberg–Marquardt on the inliers of `mask`, from `p`.
Pose Refine(const Pose& p, const std::vector<cv::Point2d>& x, const std::vector<cv::Point3d>& X,
            const std::vector<char>& mask, const cv::Mat& K) {
  std::vector<cv::Point2d> xi;
  std::vector<cv::Point3d> Xi;
  for (size_t i = 0; i < x.size(); ++i) {
    if (mask[i]) xi.push_back(x[i]), Xi.push_back(X[i]);
  }
  if (xi.size() < 4) return p;
  cv::Mat R(3, 3, CV_64F), rvec, tvec(3, 1, CV_64F);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) R.at<double>(r, c) = p.R(r, c);
    tvec.at<double>(r) = p.t[r];
  }
  cv::Rodrigues(R, rvec);
  cv::solvePnPRefineLM(Xi, xi, K, cv::noArray(), rvec, tvec,
                       cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30,
                                        1e-10));
  return FromRvec(rvec, tvec);
}

int IterationsNeeded(int inliers, int n, double confidence, int sample) {
  const double w = static_cast<double>(inliers) / n;
  const double p_clean = std::pow(w, sample);
  if (p_clean >= 1.0) return 0;
  if (p_clean <= 0.0) return std::numeric_limits<int>::max();
  const double k = std::log(1.0 - confidence) / std::log(1.0 - p_clean);
  return k >= std::numeric_limits<int>::max() ? std::numeric_limits<int>::max()
                                              : static_cast<int>(std::ceil(k));
}

}  // namespace

AbsolutePoseResult EstimateAbsolutePose(const std::vector<cv::Point2d>& points2d,
                                        const std::vector<cv::Point3d>& points3d,
                                        const PinholeIntrinsics& k,
                                        const AbsolutePoseOptions& options) {
  options.Check();
  internal::CheckCorrespondences2D3D(points2d, points3d, "absolute pose:");
  internal::CheckPinholeIntrinsics(k, "absolute pose:");
  AbsolutePoseResult result;
  const int n = static_cast<int>(points2d.size());
  if (n < options.min_inliers) {
    result.failure = "too few 2D-3D correspondences (" + std::to_string(n) + " < " +
                     std::to_string(options.min_inliers) + ")";
    return result;
  }
  const cv::Mat K(internal::CameraMatrix(k));
  const double threshold2 = options.max_reprojection_error * options.max_reprojection_error;
  std::mt19937_64 rng(options.seed);
  std::uniform_int_distribution<int> pick(0, n - 1);
  Pose best;
  PoseScore best_score;
  int needed = options.max_iterations;
  int it = 0;
  std::vector<cv::Point2d> s2(3);
  std::vector<cv::Point3d> s3(3);
  std::vector<char> mask;
  for (; it < std::max(options.min_iterations, std::min(needed, options.max_iterations)); ++it) {
    int idx[3];
    idx[0] = pick(rng);
    do idx[1] = pick(rng); while (idx[1] == idx[0]);
    do idx[2] = pick(rng); while (idx[2] == idx[0] || idx[2] == idx[1]);
    for (int j = 0; j < 3; ++j) s2[j] = points2d[idx[j]], s3[j] = points3d[idx[j]];
    std::vector<cv::Mat> rvecs, tvecs;
    int solutions = 0;
    try {
      solutions = cv::solveP3P(s3, s2, K, cv::noArray(), rvecs, tvecs, cv::SOLVEPNP_P3P);
    } catch (const cv::Exception&) {
      continue;  // a degenerate sample (collinear points)
    }
    for (int s = 0; s < solutions; ++s) {
      Pose p = FromRvec(rvecs[s], tvecs[s]);
      PoseScore score = Score(p, points2d, points3d, k, threshold2, &mask);
      if (!(score.cost < best_score.cost)) continue;
      // Local optimisation: refine on the inliers, keep it if it costs less.
      if (score.inliers >= 4) {
        const Pose q = Refine(p, points2d, points3d, mask, K);
        const PoseScore qs = Score(q, points2d, points3d, k, threshold2, nullptr);
        if (qs.cost < score.cost) p = q, score = qs;
      }
      best = p;
      best_score = score;
      needed = IterationsNeeded(best_score.inliers, n, options.confidence, 3);
    }
  }
  result.iterations = it;
  if (best_score.inliers < options.min_inliers) {
    result.failure = "too few inliers (" + std::to_string(best_score.inliers) + " of " +
                     std::to_string(n) + " correspondences; need " +
                     std::to_string(options.min_inliers) + ")";
    return result;
  }
  // Final refinement on the inliers until the cost stops falling (the inlier
  // set may grow), at most a few rounds.
  for (int round = 0; round < 4; ++round) {
    Score(best, points2d, points3d, k, threshold2, &mask);
    const Pose q = Refine(best, points2d, points3d, mask, K);
    const PoseScore qs = Score(q, points2d, points3d, k, threshold2, nullptr);
    if (!(qs.cost < best_score.cost)) break;
    best = q;
    best_score = qs;
  }
  result.num_inliers = Score(best, points2d, points3d, k, threshold2, &result.inliers).inliers;
  result.success = true;
  result.R = best.R;
  result.t = best.t;
  return result;
}

}  // namespace rcm
