#include "rcm/geometry/pose_error.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "rcm/util/check.h"

namespace rcm {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;
constexpr double kInf = std::numeric_limits<double>::infinity();

}  // namespace

double RotationError(const cv::Matx33d& R_gt, const cv::Matx33d& R) {
  const double c = std::clamp((cv::trace(R_gt.t() * R) - 1.0) / 2.0, -1.0, 1.0);
  return std::abs(std::acos(c)) * kRadToDeg;
}

double TranslationError(const cv::Vec3d& t_gt, const cv::Vec3d& t) {
  const double n_gt = cv::norm(t_gt);
  const double n = cv::norm(t);
  if (n_gt < 1e-12) return 0.0;
  if (n < 1e-12 || !std::isfinite(n)) return kInf;
  const double c = std::clamp(t_gt.dot(t) / (n_gt * n), -1.0, 1.0);
  const double e = std::acos(c) * kRadToDeg;
  return std::min(e, 180.0 - e);
}

PoseError PoseError::Failed() { return {kInf, kInf}; }

PoseError ComputePoseError(const cv::Matx33d& R_gt, const cv::Vec3d& t_gt, const cv::Matx33d& R,
                           const cv::Vec3d& t) {
  return {RotationError(R_gt, R), TranslationError(t_gt, t)};
}

std::vector<double> PoseAuc(const std::vector<double>& errors,
                            const std::vector<double>& thresholds) {
  for (double t : thresholds) {
    RCM_CHECK(t > 0 && std::isfinite(t), "PoseAuc: thresholds must be positive, got ", t);
  }
  std::vector<double> aucs(thresholds.size(), 0.0);
  if (errors.empty()) return aucs;
  for (std::size_t i = 0; i < errors.size(); ++i) {
    RCM_CHECK(!std::isnan(errors[i]), "PoseAuc: error ", i, " is NaN");
  }
  // The recall curve: (0, 0), then (e_i, (i + 1) / n) for the sorted errors.
  std::vector<double> e = errors;
  std::sort(e.begin(), e.end());
  const double n = static_cast<double>(e.size());
  std::vector<double> x{0.0}, y{0.0};
  for (std::size_t i = 0; i < e.size(); ++i) {
    x.push_back(e[i]);
    y.push_back((i + 1) / n);
  }
  for (std::size_t k = 0; k < thresholds.size(); ++k) {
    const double t = thresholds[k];
    // First index with x >= t (numpy.searchsorted, side 'left'); >= 1 as t > 0.
    const std::size_t last = std::lower_bound(x.begin(), x.end(), t) - x.begin();
    double area = 0.0;
    for (std::size_t i = 1; i < last; ++i) area += (x[i] - x[i - 1]) * (y[i] + y[i - 1]) / 2.0;
    area += (t - x[last - 1]) * y[last - 1];  // held at the last recall up to t
    aucs[k] = area / t;
  }
  return aucs;
}

}  // namespace rcm
