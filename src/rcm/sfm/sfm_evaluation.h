// `rcm eval sfm OUTPUT CAMERAS_TXT`: a reconstruction against ground-truth
// cameras, openMVG's protocol: the reconstructed camera centres are aligned
// to the ground truth by a similarity (robustly: least median of squares over
// minimal sets of 3 centres, then least squares on the inliers), then
// registered images, camera position error (m) and rotation error (deg) are
// reported, with the model's points, track length and reprojection error.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "rcm/sfm/colmap_model.h"

namespace rcm {

// The model's rotation as OpenCV's matrix, and back.
cv::Matx33d ToMatx(const Mat3& m);
Mat3 FromMatx(const cv::Matx33d& c);
// The median of `v`; infinite when `v` is empty (no camera or query scored).
double MedianOrInfinity(std::vector<double> v);

// X_gt = s·R·X + t.
struct Similarity {
  double s = 1;
  Mat3 R{{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
  Vec3 t{};
  Vec3 Apply(const Vec3& x) const;
};

// Least-squares similarity from `src` to `dst` (Umeyama 1991), >= 3 points
// not all on a line; throws rcm::Error otherwise.
Similarity FitSimilarity(const std::vector<Vec3>& src, const std::vector<Vec3>& dst);

struct RobustSimilarity {
  Similarity transform;
  std::vector<bool> inliers;
};
// LMedS over minimal sets (all triples up to 2000, else 2000 seeded draws),
// inliers within 2.5·1.4826·√median of the squared residuals (at least 3),
// then FitSimilarity on them. Degenerate sets are skipped.
RobustSimilarity FitSimilarityRobust(const std::vector<Vec3>& src, const std::vector<Vec3>& dst);

// Aligns cameras by their whole poses (src in the model's frame, dst in the
// ground truth's, both world to camera): the rotation from the orientations
// (the chordal mean of R_dstᵢᵀ·R_srcᵢ over the cameras within 5° of the one
// most agree with), then scale and translation by least squares on those
// cameras' centres, refitted once without centres off by more than 3× the
// median residual (and 1 mm). Centres alone leave the rotation about their
// line free when the cameras lie near one line (a walk past a facade).
// Throws rcm::Error on fewer than 2 cameras or lists of different lengths.
RobustSimilarity FitSimilarityFromPoses(const std::vector<CameraPose>& src,
                                        const std::vector<CameraPose>& dst);

struct SfmEvaluation {
  int images = 0;      // ground-truth cameras
  int registered = 0;  // of those, in the reconstruction
  double position_error_median_m = 0, position_error_max_m = 0;
  double rotation_error_median_deg = 0, rotation_error_max_deg = 0;
  int points = 0;
  double track_length_mean = 0;
  double reprojection_error_mean_px = 0;
  int alignment_inliers = 0;
  // Per registered image: name, position and rotation errors.
  struct Camera {
    std::string name;
    double position_error_m = 0, rotation_error_deg = 0;
    Vec3 gt_centre{}, aligned_centre{};
  };
  std::vector<Camera> cameras;
  std::vector<Vec3> aligned_points;  // the model's points in the ground truth's frame
  std::vector<Vec3> gt_centres;      // all ground-truth centres
  std::vector<std::string> unregistered;  // ground-truth names not in the model
};

// `model_dir` holds cameras.txt, images.txt, points3D.txt (rcm sfm writes
// them to OUTPUT/sparse/; OUTPUT itself is accepted too). Fewer than 3
// registered images: the errors are infinite (no similarity can be fitted).
SfmEvaluation EvaluateSfm(const std::filesystem::path& model_dir,
                          const std::filesystem::path& ground_truth);

// The keys of issue 10: images, registered, position_error_median_m, ...
nlohmann::ordered_json ToJson(const SfmEvaluation& e);
std::string SfmTable(const std::string& label, const SfmEvaluation& e);

// Top view (the ground truth's two main axes): ground-truth cameras, aligned
// cameras joined to theirs, and the points.
cv::Mat DrawSfmTopView(const SfmEvaluation& e, const std::string& title, int size = 900);

}  // namespace rcm
