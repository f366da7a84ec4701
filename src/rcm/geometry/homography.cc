#include "rcm/geometry/homography.h"

#include <cmath>
#include <limits>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "rcm/geometry/internal.h"
#include "rcm/util/check.h"

namespace rcm {

HomographyResult EstimateHomography(const std::vector<cv::Point2d>& points0,
                                    const std::vector<cv::Point2d>& points1,
                                    const HomographyOptions& options) {
  options.Check();
  internal::CheckCorrespondences(points0, points1, "EstimateHomography");
  HomographyResult result;
  if (points0.size() < 4) return result;

  const std::vector<int> order = internal::SeededOrder(points0.size(), options.ransac.seed);
  cv::setRNGSeed(options.ransac.seed);
  cv::Mat mask;
  cv::Mat H;
  try {
    H = cv::findHomography(internal::Reorder(points0, order), internal::Reorder(points1, order),
                           internal::OpenCvMethodFlag(options.ransac.method),
                           options.ransac.threshold, mask, options.ransac.max_iterations,
                           options.ransac.confidence);
  } catch (const cv::Exception&) {
    return result;  // OpenCV rejects some degenerate configurations by throwing
  }
  if (H.empty() || H.rows != 3 || H.cols != 3) return result;
  H.convertTo(H, CV_64F);
  if (!cv::checkRange(H)) return result;

  result.success = true;
  result.H = cv::Matx33d(H);
  result.inliers = internal::MaskInOriginalOrder(mask, order);
  for (char c : result.inliers) result.num_inliers += c != 0;
  return result;
}

cv::Point2d WarpPoint(const cv::Matx33d& H, const cv::Point2d& point) {
  const cv::Vec3d p = H * cv::Vec3d(point.x, point.y, 1.0);
  if (p[2] == 0.0) {
    const double inf = std::numeric_limits<double>::infinity();
    return {inf, inf};
  }
  return {p[0] / p[2], p[1] / p[2]};
}

std::vector<cv::Point2d> ImageCorners(int width, int height) {
  RCM_CHECK(width >= 1 && height >= 1, "image size must be positive, got ", width, "x", height);
  const double w = width - 1.0, h = height - 1.0;
  return {{0.0, 0.0}, {w, 0.0}, {w, h}, {0.0, h}};
}

double CornerError(const cv::Matx33d& H_gt, const cv::Matx33d& H_est, int width, int height) {
  double sum = 0.0;
  for (const cv::Point2d& c : ImageCorners(width, height)) {
    const cv::Point2d a = WarpPoint(H_gt, c);
    const cv::Point2d b = WarpPoint(H_est, c);
    const double d = std::hypot(a.x - b.x, a.y - b.y);
    if (!std::isfinite(d)) return std::numeric_limits<double>::infinity();
    sum += d;
  }
  return sum / 4.0;
}

std::vector<double> ReprojectionErrors(const std::vector<cv::Point2d>& points0,
                                       const std::vector<cv::Point2d>& points1,
                                       const cv::Matx33d& H) {
  RCM_CHECK(points0.size() == points1.size(), "ReprojectionErrors: ", points0.size(),
            " points in image 0 but ", points1.size(), " in image 1");
  std::vector<double> errors(points0.size());
  for (std::size_t i = 0; i < points0.size(); ++i) {
    const cv::Point2d w = WarpPoint(H, points0[i]);
    const double d = std::hypot(w.x - points1[i].x, w.y - points1[i].y);
    errors[i] = std::isfinite(d) ? d : std::numeric_limits<double>::infinity();
  }
  return errors;
}

}  // namespace rcm
