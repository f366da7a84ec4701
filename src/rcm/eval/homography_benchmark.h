// The homography benchmark on HPatches-layout folders (HPatches: Balntas et
// al., CVPR 2017): per pair, the mean corner error of an H estimated from the
// matches (homography accuracy at 1/3/5 px) and the share of matches within
// t px of the ground-truth warp (MMA, D2-Net's protocol: Dusmanu et al., CVPR
// 2019), t = 1..10. See docs/eval.md for the exact protocol.
#pragma once

#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "rcm/geometry/homography.h"
#include "rcm/matching/matches.h"

namespace rcm {

// Thresholds of the homography accuracy (px) and of the MMA (px).
inline constexpr std::array<double, 3> kHomographyAccuracyThresholds = {1, 3, 5};
inline constexpr int kMmaMaxThreshold = 10;  // MMA at 1, 2, ..., 10 px

// One pair of a sequence: reference image 1 and view k, with H_1_k mapping
// pixels of image 1 to pixels of image k.
struct HomographyPair {
  std::string sequence;  // the folder's name, e.g. "v_graffiti" or "graf"
  int k = 0;             // the other view's number
  std::filesystem::path image0;  // 1.*
  std::filesystem::path image1;  // k.* (may be missing: the pair then fails to load)
  cv::Matx33d H = cv::Matx33d::eye();  // H_1_k

  // "sequence/1-k": the pair's key in results and pictures.
  std::string Name() const;
};

// The folders to evaluate: each argument that holds a sequence (a `1.*`
// image or an `H_1_*` file) is one; any other folder is expanded to its
// subfolders (sorted by name; hidden ones skipped), each of which must be a
// sequence. Throws rcm::Error naming an argument that does not exist, is not
// a folder, or has neither a sequence nor subfolders.
std::vector<std::filesystem::path> FindHomographySequences(
    const std::vector<std::filesystem::path>& dirs);

// The pairs (1, k) of one sequence folder, k ascending: one per `H_1_k` file
// (k a whole number >= 2). The image `k.*` takes the first existing of the
// extensions png, jpg, jpeg, ppm, pgm, pnm, bmp, tif, tiff, webp (any case);
// when none exists the pair is kept with a missing image (it fails to load
// and counts as failed). Throws rcm::Error naming the folder when it has no
// `1.*` image or no `H_1_k` file, and naming the file when an H_1_k does not
// hold 9 finite numbers with H(2,2) != 0 and a non-zero determinant.
std::vector<HomographyPair> LoadHomographySequence(const std::filesystem::path& dir);

// Reads a 3x3 matrix of whitespace-separated numbers (HPatches' H_1_k).
// Throws rcm::Error naming the file when it is missing or malformed.
cv::Matx33d ReadHomographyFile(const std::filesystem::path& path);

// HPatches' split by folder name: "i_*" illumination, "v_*" viewpoint, other
// names belong to neither (they count in the overall figures only).
enum class HomographySubset { kAll, kIllumination, kViewpoint };
HomographySubset SequenceSubset(const std::string& sequence);
std::string HomographySubsetName(HomographySubset subset);  // "all", "illumination", "viewpoint"

// What one pair gives.
struct HomographyPairResult {
  std::string name;      // HomographyPair::Name()
  std::string sequence;  // HomographyPair::sequence
  // True when an image failed to load or the matcher threw; `error` says why.
  // A failed pair counts as wrong at every threshold and its MMA as 0.
  bool failed = false;
  std::string error;
  int num_matches = 0;
  // Whether RANSAC found an H, its inliers, and its mean corner error
  // (infinite when no H was found or the pair failed).
  bool homography_found = false;
  int num_inliers = 0;
  double corner_error = 0.0;
  // mma[t-1]: share of matches with reprojection error <= t px under the
  // ground truth, t = 1..10 (0 when there are no matches).
  std::array<double, kMmaMaxThreshold> mma{};
  // Matcher time (seconds), image loading and estimation excluded.
  double seconds = 0.0;
  // The rotation search's turn of image k the matches came from (Matches::quarter_turns).
  int quarter_turns = 0;
};

// Scores the matches of one pair: matches.points0 in image 1 (of size
// `size0`), matches.points1 in image k; H estimated with `options`.
HomographyPairResult EvaluateHomographyPair(const HomographyPair& pair, const Matches& matches,
                                            const cv::Size& size0,
                                            const HomographyOptions& options = {});

// A failed pair (see HomographyPairResult::failed).
HomographyPairResult FailedHomographyPair(const HomographyPair& pair, const std::string& error);

struct HomographySummary {
  int pairs = 0;   // pairs evaluated, failed ones included
  int failed = 0;  // pairs that failed to load or match
  // accuracy[i]: share of pairs with corner error < kHomographyAccuracyThresholds[i].
  std::array<double, 3> accuracy{};
  // mma[t-1]: mean over pairs of the pair's MMA at t px.
  std::array<double, kMmaMaxThreshold> mma{};
  // Mean matches per pair and mean matcher seconds per pair, over the pairs
  // that did not fail (0 when all failed).
  double matches = 0.0;
  double seconds_per_pair = 0.0;
};

// Aggregates the results of `subset` (kAll: all of them). Empty in, zeros out.
HomographySummary SummarizeHomography(const std::vector<HomographyPairResult>& results,
                                      HomographySubset subset = HomographySubset::kAll);

}  // namespace rcm
