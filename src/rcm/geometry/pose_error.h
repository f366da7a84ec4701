// Relative pose errors and their AUC, as SuperGlue (Sarlin et al., CVPR 2020)
// defines them and LoFTR / RCM report them.
#pragma once

#include <vector>

#include <opencv2/core.hpp>

namespace rcm {

// Angle of R_gt^T R in degrees, in [0, 180].
double RotationError(const cv::Matx33d& R_gt, const cv::Matx33d& R);

// Angle between t_gt and t in degrees, folded to min(e, 180 - e) because an
// essential matrix fixes t only up to sign: in [0, 90]. Zero when t_gt is
// (numerically) zero, where the direction is undefined; infinite when t is
// zero.
double TranslationError(const cv::Vec3d& t_gt, const cv::Vec3d& t);

struct PoseError {
  double rotation_deg = 0.0;     // RotationError
  double translation_deg = 0.0;  // TranslationError
  // The pose error the AUC is computed over: the larger of the two.
  double max() const { return rotation_deg > translation_deg ? rotation_deg : translation_deg; }
  // Both infinite: what a pair whose pose could not be estimated counts as.
  static PoseError Failed();
};

// Errors of an estimated relative pose (R, t) against the ground truth
// (R_gt, t_gt), both X1 = R X0 + t.
PoseError ComputePoseError(const cv::Matx33d& R_gt, const cv::Vec3d& t_gt, const cv::Matx33d& R,
                           const cv::Vec3d& t);

// Area under the recall curve of `errors` up to each threshold, divided by
// the threshold (in [0, 1]; SuperGlue's pose_auc): sort the errors, take the
// recall curve (e_i, i/n) starting at (0, 0), cut it at the threshold (the
// last recall value held up to it) and integrate by trapezoids. Infinite
// errors (failed pairs) count in n but never reach a threshold. Empty errors
// give zeros. Throws rcm::Error on a non-positive threshold or a NaN error.
std::vector<double> PoseAuc(const std::vector<double>& errors,
                            const std::vector<double>& thresholds);

}  // namespace rcm
