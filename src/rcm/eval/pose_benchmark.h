// The relative pose benchmark on SuperGlue-format pairs files (Sarlin et al.,
// CVPR 2020; the protocol LoFTR and RCM use on MegaDepth and ScanNet): per
// pair, the pose from an essential matrix estimated on the matches, its error
// against the ground truth (AUC@5/10/20 deg), and the share of matches with a
// small epipolar error (matching precision). See docs/eval.md.
#pragma once

#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "rcm/geometry/epipolar.h"
#include "rcm/geometry/pose_error.h"
#include "rcm/matching/matches.h"

namespace rcm {

// AUC thresholds in degrees.
inline constexpr std::array<double, 3> kPoseAucThresholds = {5, 10, 20};

// One line of a pairs file: `name0 name1 rot0 rot1 K0(9) K1(9) T_0to1(16)`.
struct PosePair {
  std::string name0, name1;  // image paths relative to the image root
  // EXIF rotations: the image is to be rotated by rot * 90 degrees
  // counter-clockwise (numpy.rot90) before matching; 0, 1, 2 or 3.
  int rot0 = 0, rot1 = 0;
  cv::Matx33d K0, K1;  // camera matrices of the stored images (row-major)
  cv::Matx44d T_0to1;  // camera 0 to camera 1: X1 = R X0 + t (row-major)
  int line = 0;        // line number in the pairs file (1-based)

  // "name0 name1": the pair's key in results.
  std::string Name() const;
};

// Reads a pairs file. Blank lines and lines starting with '#' are skipped.
// Throws rcm::Error naming the file and line number when a line does not have
// 38 fields, a field is not a number, a rotation is not 0..3, a K is not a
// camera matrix (positive focal lengths, last row 0 0 1) or T's last row is
// not 0 0 0 1; and naming the file when it cannot be read or has no pairs.
std::vector<PosePair> ReadPosePairs(const std::filesystem::path& path);

// Writes `pairs` in the format ReadPosePairs reads (17 significant digits, so
// that they read back exactly), atomically. Throws rcm::Error naming the file
// when it cannot be written, or the pair when a name is empty or holds
// whitespace (the format splits on it).
void WritePosePairs(const std::filesystem::path& path, const std::vector<PosePair>& pairs);

// An image ready for matching and its camera matrix.
struct PoseView {
  cv::Mat image;
  cv::Matx33d K;
};

// What the benchmark does to an image before matching, SuperGlue's order:
// 1. when resize_long_side > 0, resize to (round(w s), round(h s)) with
//    s = resize_long_side / max(w, h) (bilinear), and scale K's first row by
//    w'/w and its second by h'/h;
// 2. rotate by rotation * 90 degrees counter-clockwise and rotate K with it.
// Throws rcm::Error on an empty image, a rotation outside 0..3 or a negative
// resize.
PoseView PreparePoseView(const cv::Mat& image, const cv::Matx33d& K, int rotation,
                         int resize_long_side);

// The relative pose between the rotated cameras: Rz(rot1) T_0to1 Rz(rot0)^-1,
// where Rz(r) is the in-plane rotation of the camera frame that goes with
// rotating its image by r * 90 degrees counter-clockwise.
cv::Matx44d RotateRelativePose(const cv::Matx44d& T_0to1, int rot0, int rot1);

struct PoseEvalOptions {
  // Essential matrix estimation: RANSAC, 0.5 px over the mean focal length,
  // confidence 0.99999 (the paper's protocol).
  RelativePoseOptions pose;
  // A match is correct when its symmetric epipolar error under the
  // ground-truth pose, in normalised coordinates (SymmetricEpipolarErrors),
  // is below this: 1e-4 for MegaDepth-like data, 5e-4 for ScanNet-like data.
  double epipolar_threshold = 1e-4;

  // Throws rcm::Error naming the first bad field.
  void Check() const;
};

struct PosePairResult {
  std::string name;  // PosePair::Name()
  // True when an image failed to load or the matcher threw; `error` says why.
  // A failed pair counts with infinite pose error and precision 0.
  bool failed = false;
  std::string error;
  int num_matches = 0;
  // Whether a pose was found, with how many inliers (cheirality passed).
  bool pose_found = false;
  int num_inliers = 0;
  // Errors in degrees (infinite when no pose was found or the pair failed).
  double rotation_error = 0.0;
  double translation_error = 0.0;
  // Share of matches with epipolar error < epipolar_threshold (0 without matches).
  double precision = 0.0;
  // Matcher time (seconds), image loading and estimation excluded.
  double seconds = 0.0;
  // The rotation search's turn of image 1 the matches came from (Matches::quarter_turns).
  int quarter_turns = 0;

  // The pose error the AUC is computed over: max(rotation, translation).
  double pose_error() const {
    return rotation_error > translation_error ? rotation_error : translation_error;
  }
};

// Scores the matches of one pair, given in pixels of the prepared images
// whose camera matrices are K0 and K1; T_0to1 is the (rotated) ground truth.
PosePairResult EvaluatePosePair(const std::string& name, const Matches& matches,
                                const cv::Matx33d& K0, const cv::Matx33d& K1,
                                const cv::Matx44d& T_0to1, const PoseEvalOptions& options = {});

// A failed pair (see PosePairResult::failed).
PosePairResult FailedPosePair(const std::string& name, const std::string& error);

struct PoseSummary {
  int pairs = 0;   // pairs evaluated, failed ones included
  int failed = 0;  // pairs that failed to load or match
  // auc[i]: PoseAuc at kPoseAucThresholds[i] over all pairs, in percent.
  std::array<double, 3> auc{};
  // Mean over pairs of the pair's precision, in percent.
  double precision = 0.0;
  // Mean matches and matcher seconds per pair, over pairs that did not fail.
  double matches = 0.0;
  double seconds_per_pair = 0.0;
};

// Aggregates per-pair results. Empty in, zeros out.
PoseSummary SummarizePose(const std::vector<PosePairResult>& results);

}  // namespace rcm
