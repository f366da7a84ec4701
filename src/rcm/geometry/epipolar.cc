#include "rcm/geometry/epipolar.h"

#include <cmath>
#include <limits>

#include <opencv2/calib3d.hpp>

#include "rcm/geometry/internal.h"
#include "rcm/util/check.h"

namespace rcm {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Splits an (3k) x 3 stack of matrices into its 3x3 blocks.
std::vector<cv::Matx33d> SplitStack(const cv::Mat& stack) {
  std::vector<cv::Matx33d> out;
  if (stack.empty() || stack.cols != 3 || stack.rows % 3 != 0) return out;
  cv::Mat m;
  stack.convertTo(m, CV_64F);
  for (int r = 0; r + 3 <= m.rows; r += 3) {
    const cv::Mat block = m.rowRange(r, r + 3);
    if (!cv::checkRange(block)) continue;
    out.emplace_back(cv::Matx33d(block.clone()));
  }
  return out;
}

}  // namespace

FundamentalResult EstimateFundamental(const std::vector<cv::Point2d>& points0,
                                      const std::vector<cv::Point2d>& points1,
                                      const FundamentalOptions& options) {
  options.Check();
  internal::CheckCorrespondences(points0, points1, "EstimateFundamental");
  FundamentalResult result;
  if (points0.size() < 8) return result;

  const std::vector<int> order = internal::SeededOrder(points0.size(), options.ransac.seed);
  cv::setRNGSeed(options.ransac.seed);
  cv::Mat mask;
  cv::Mat F;
  try {
    F = cv::findFundamentalMat(internal::Reorder(points0, order), internal::Reorder(points1, order),
                               internal::OpenCvMethodFlag(options.ransac.method),
                               options.ransac.threshold, options.ransac.confidence,
                               options.ransac.max_iterations, mask);
  } catch (const cv::Exception&) {
    return result;
  }
  const std::vector<cv::Matx33d> candidates = SplitStack(F);
  if (candidates.empty()) return result;
  result.success = true;
  result.F = candidates.front();
  result.inliers = internal::MaskInOriginalOrder(mask, order);
  for (char c : result.inliers) result.num_inliers += c != 0;
  return result;
}

EssentialResult EstimateEssential(const std::vector<cv::Point2d>& points0,
                                  const std::vector<cv::Point2d>& points1, const cv::Matx33d& K0,
                                  const cv::Matx33d& K1, const RelativePoseOptions& options) {
  options.Check();
  internal::CheckCorrespondences(points0, points1, "EstimateEssential");
  internal::CheckCameraMatrix(K0, "K0");
  internal::CheckCameraMatrix(K1, "K1");
  EssentialResult result;
  if (points0.size() < 5) return result;

  const std::vector<cv::Point2d> x0 = NormalizePoints(points0, K0);
  const std::vector<cv::Point2d> x1 = NormalizePoints(points1, K1);
  // SuperGlue's normalisation of the threshold: mean of fx0 and fy1.
  const double threshold = options.ransac.threshold / ((K0(0, 0) + K1(1, 1)) / 2.0);

  const std::vector<int> order = internal::SeededOrder(points0.size(), options.ransac.seed);
  cv::setRNGSeed(options.ransac.seed);
  cv::Mat mask;
  cv::Mat E;
  try {
    E = cv::findEssentialMat(internal::Reorder(x0, order), internal::Reorder(x1, order),
                             cv::Mat::eye(3, 3, CV_64F),
                             internal::OpenCvMethodFlag(options.ransac.method),
                             options.ransac.confidence, threshold, options.ransac.max_iterations,
                             mask);
  } catch (const cv::Exception&) {
    return result;
  }
  result.candidates = SplitStack(E);
  if (result.candidates.empty()) return result;
  result.success = true;
  result.inliers = internal::MaskInOriginalOrder(mask, order);
  for (char c : result.inliers) result.num_inliers += c != 0;
  return result;
}

RelativePoseResult EstimateRelativePose(const std::vector<cv::Point2d>& points0,
                                        const std::vector<cv::Point2d>& points1,
                                        const cv::Matx33d& K0, const cv::Matx33d& K1,
                                        const RelativePoseOptions& options) {
  const EssentialResult essential = EstimateEssential(points0, points1, K0, K1, options);
  RelativePoseResult result;
  if (!essential.success) return result;

  const std::vector<cv::Point2d> x0 = NormalizePoints(points0, K0);
  const std::vector<cv::Point2d> x1 = NormalizePoints(points1, K1);
  cv::Mat ransac_mask(static_cast<int>(essential.inliers.size()), 1, CV_8U);
  for (std::size_t i = 0; i < essential.inliers.size(); ++i) {
    ransac_mask.at<unsigned char>(static_cast<int>(i)) = essential.inliers[i] ? 255 : 0;
  }
  for (const cv::Matx33d& E : essential.candidates) {
    cv::Mat mask = ransac_mask.clone();
    cv::Mat R, t;
    int n = 0;
    try {
      n = cv::recoverPose(cv::Mat(E), x0, x1, cv::Mat::eye(3, 3, CV_64F), R, t, 1e9, mask);
    } catch (const cv::Exception&) {
      continue;
    }
    if (n > result.num_inliers) {
      result.success = true;
      result.num_inliers = n;
      result.E = E;
      R.convertTo(R, CV_64F);
      t.convertTo(t, CV_64F);
      result.R = cv::Matx33d(R);
      result.t = cv::Vec3d(t.at<double>(0), t.at<double>(1), t.at<double>(2));
      result.inliers = internal::MaskToVector(mask, points0.size());
    }
  }
  return result;
}

std::vector<cv::Point2d> NormalizePoints(const std::vector<cv::Point2d>& points,
                                         const cv::Matx33d& K) {
  internal::CheckCameraMatrix(K, "camera matrix");
  const cv::Matx33d K_inv = K.inv();
  std::vector<cv::Point2d> out(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    const cv::Vec3d p = K_inv * cv::Vec3d(points[i].x, points[i].y, 1.0);
    out[i] = {p[0] / p[2], p[1] / p[2]};
  }
  return out;
}

cv::Matx33d EssentialFromPose(const cv::Matx33d& R, const cv::Vec3d& t) {
  const cv::Matx33d t_skew(0, -t[2], t[1], t[2], 0, -t[0], -t[1], t[0], 0);
  return t_skew * R;
}

cv::Matx33d FundamentalFromPose(const cv::Matx33d& K0, const cv::Matx33d& K1,
                                const cv::Matx33d& R, const cv::Vec3d& t) {
  internal::CheckCameraMatrix(K0, "K0");
  internal::CheckCameraMatrix(K1, "K1");
  return K1.inv().t() * EssentialFromPose(R, t) * K0.inv();
}

namespace {
// Shared part of the two epipolar errors: r = x1^T M x0, l1 = M x0, l0 = M^T x1.
template <typename Combine>
std::vector<double> EpipolarErrors(const std::vector<cv::Point2d>& points0,
                                   const std::vector<cv::Point2d>& points1, const cv::Matx33d& M,
                                   const char* where, Combine combine) {
  RCM_CHECK(points0.size() == points1.size(), where, ": ", points0.size(),
            " points in image 0 but ", points1.size(), " in image 1");
  std::vector<double> errors(points0.size());
  for (std::size_t i = 0; i < points0.size(); ++i) {
    const cv::Vec3d x0(points0[i].x, points0[i].y, 1.0);
    const cv::Vec3d x1(points1[i].x, points1[i].y, 1.0);
    const cv::Vec3d l1 = M * x0;
    const cv::Vec3d l0 = M.t() * x1;
    const double r = x1.dot(l1);
    const double n1 = l1[0] * l1[0] + l1[1] * l1[1];
    const double n0 = l0[0] * l0[0] + l0[1] * l0[1];
    const double e = combine(r * r, n1, n0);
    errors[i] = std::isfinite(e) ? e : kInf;
  }
  return errors;
}
}  // namespace

std::vector<double> SymmetricEpipolarErrors(const std::vector<cv::Point2d>& points0,
                                            const std::vector<cv::Point2d>& points1,
                                            const cv::Matx33d& M) {
  return EpipolarErrors(points0, points1, M, "SymmetricEpipolarErrors",
                        [](double r2, double n1, double n0) {
                          if (n1 == 0.0 || n0 == 0.0) return kInf;
                          return r2 * (1.0 / n1 + 1.0 / n0);
                        });
}

std::vector<double> SampsonErrors(const std::vector<cv::Point2d>& points0,
                                  const std::vector<cv::Point2d>& points1, const cv::Matx33d& M) {
  return EpipolarErrors(points0, points1, M, "SampsonErrors", [](double r2, double n1, double n0) {
    const double n = n1 + n0;
    return n == 0.0 ? kInf : r2 / n;
  });
}

}  // namespace rcm
