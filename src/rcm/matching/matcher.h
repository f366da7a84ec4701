// One interface for every matcher the tools offer (RCM, RCM-Lite, SIFT, ORB,
// AKAZE, ALIKE-N, ALIKE-L), and one factory that builds them from options.
#pragma once

#include <array>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "rcm/matching/matches.h"
#include "rcm/model/config.h"

namespace rcm {

enum class MatcherMethod { kRcm, kRcmLite, kSift, kOrb, kAkaze, kAlikeN, kAlikeL };

// "rcm", "rcm-lite", "sift", "orb", "akaze", "alike-n", "alike-l"; throws
// rcm::Error on anything else.
MatcherMethod ParseMatcherMethod(const std::string& name);
std::string MatcherMethodName(MatcherMethod method);
// kRcm or kRcmLite: RCM's own networks.
bool IsRcm(MatcherMethod method);
// The network variant of kRcm (Variant::kRcm) or kRcmLite (kRcmLite); throws
// rcm::Error for the other methods.
Variant RcmVariant(MatcherMethod method);
// kAlikeN or kAlikeL: ALIKE keypoints and descriptors with mutual nearest
// neighbours (rcm/matching/alike_matcher.h).
bool IsAlike(MatcherMethod method);
// The learned methods, which take weights (MatcherOptions.weights): RCM and ALIKE.
bool TakesWeights(MatcherMethod method);

// The shipped weights of kRcm ("rcm.safetensors") or kRcmLite
// ("rcm_lite.safetensors"): the first that exists in $RCM_MODELS_DIR (when
// set), then, installed, <folder of librcm_cv>/../share/rcm/models (relative,
// so a prefix moved whole keeps its models), or, in the build tree, the
// source tree's models/ folder.
// Throws rcm::Error ("the shipped weights are missing; pass --weights FILE",
// listing the folders searched) when none does.
// kAlikeN / kAlikeL: the authors' weights are not shipped in the repository;
// they are read from $RCM_SHARED_DIR/pretrained/alike-{n,l}.safetensors, and
// without that file the error is "ALIKE weights not found; pass --weights
// ../shared/pretrained/alike-l.safetensors". "" for the other methods.
std::string DefaultWeightsPath(MatcherMethod method);

// Reads an image file as `method` wants it: 8-bit BGR for ALIKE (a colour
// network; grey files are replicated), 8-bit grey for the others (what
// ReadGrayImage gives). Throws rcm::Error naming the path, as those do.
cv::Mat ReadImageForMethod(const std::string& path, MatcherMethod method);

// The authors' coarse match threshold (their test setting).
inline constexpr float kPaperMatchThreshold = 0.2f;

struct MatcherOptions {
  // Which matcher to build.
  MatcherMethod method = MatcherMethod::kRcm;

  // --- RCM / RCM-Lite (and ALIKE: weights, device, threads) ---
  // Weights file (safetensors). Empty: DefaultWeightsPath(method).
  std::string weights;
  // "cpu" or "cuda" / "cuda:N".
  std::string device = "cpu";
  // Intra-op threads for LibTorch; 0 leaves LibTorch's setting unchanged
  // (its default, one per physical core as its cpuinfo counts them, can be
  // fewer than the CPUs: the tools pass CpusAvailable(), rcm/util/cpus.h).
  int threads = 0;
  // Source keypoints kept (the authors' test setting).
  int max_keypoints = 2048;
  // Coarse match probability threshold. Unset: the weights' own calibrated
  // value (their metadata, rcm/model/model_metadata.h), else
  // kPaperMatchThreshold.
  std::optional<float> match_threshold;
  // Drop matches whose fine heatmap is wider than this: its std, σx + σy, in
  // half-widths of the fine window (RCM's w = 5 at 1/2 resolution: 1.0 is
  // 4 image pixels). The fine stage is least sure where it is least right, so
  // this trades matches for pixel accuracy (MODEL_CARD.md). 0 keeps every
  // match. Unset: the weights' own calibrated bound (their metadata), else 0.
  std::optional<float> max_fine_std;
  // Detector score threshold (SuperPoint: 0.005).
  float keypoint_threshold = 0.005f;
  // Resize so that the long side is this many pixels (aspect kept; RCM:
  // rounded to the coarse stride); 0 keeps the given size (padded to the stride).
  // Every method.
  int resize_long_side = 0;
  // RCM: kBFloat16 runs the extractor's convolutions and the attention's
  // linears and products in bfloat16 (rcm/model/config.h; CPU only, needs
  // AVX-512 BF16 to be fast). ALIKE and the OpenCV methods ignore it.
  Precision precision = Precision::kFloat32;
  // Test-time scale search (rcm/matching/scale_search.h): besides the plain
  // pass, match with the larger-scale image shrunk by each factor (> 1) and
  // keep the pass with the most epipolar inliers. RCM shrinks its source
  // (the view switcher's pick), the others each image in turn. Empty: one
  // pass. Every method; costs one more match per factor (per image without
  // a switcher).
  std::vector<double> scale_search;
  // With scale_search: search only when the plain pass keeps fewer matches
  // than this (0: always); ScaleSearchOptions::below_matches.
  int scale_search_below = 0;
  // Overlap zoom (rcm/matching/overlap_zoom.h): when the first pass's
  // inliers show a scale gap of at least this (> 1) between the source and
  // the target, match again with the target cropped to them and enlarged,
  // and keep that pass if it holds (about 2x the time on such pairs). 0:
  // off. Unset: the weights' own setting (their metadata, "zoom_gap"), else
  // off. Every method (RCM: the source is the view switcher's pick).
  std::optional<float> zoom_gap;
  // RCM: the epipolar-guided second pass (RcmModelImpl::
  // MatchAlongEpipolarLines; a test-time pass, not the paper's): a
  // fundamental matrix fitted by RANSAC (1 px) to the first pass's matches
  // in the network's pixels; with at least 16 inliers each source keypoint
  // is assigned again among the target cells whose grid point lies within
  // this many network pixels of its epipolar line (and the dustbin), and
  // those matches are returned (about 5 % more time: the attention is
  // reused). 0: off. Unset: the weights' own setting (their metadata,
  // "epipolar_band"), else off. Not with given source keypoints.
  std::optional<float> epipolar_band;
  // RCM: the assignment's ratio test (InferenceOptions::peak_ratio; a
  // test-time filter, not the paper's): a coarse match is dropped when a
  // target cell more than one cell from its best holds more than this share
  // of the best's probability, in every pass (the guided pass's rivals are
  // the cells along the line). In (0, 1]; 1: off. Unset: the weights' own
  // setting (their metadata, "peak_ratio"), else off.
  std::optional<float> peak_ratio;
  // Test-time rotation search (rcm/matching/rotation_search.h; not the
  // paper's): when the plain pass has fewer epipolar inliers (3 px) than
  // this, match again with image 1 turned by one, two and three quarter
  // turns and keep the turn with the most inliers if it has more than 1.5x
  // the plain pass's (up to 4x the time on such pairs). For photos taken
  // sideways or upside down: RCM's features are not rotation invariant. 0:
  // off. Unset: the weights' own setting (their metadata,
  // "rotation_search_below"), else off. Every method.
  std::optional<int> rotation_search_below;
  // RCM: the source offset {even, odd} in pixels, added to each source
  // point (and detected keypoint) by the parity of its network pixel, x and
  // y alike. Why: the fine stage reads the source at its stride-2 cell, so
  // its target estimate belongs to a point that depends on whether the
  // keypoint is the cell's even or odd pixel (the fifth model: +0.11 / -0.42
  // px; models/MODEL_CARD.md, "Source offset"). {0, 0}: the points as
  // detected (the authors'). Unset: the weights' own ("source_offset"), else
  // {0, 0}. Given source keypoints (MatchWithSourceKeypoints) stay as given.
  std::optional<std::array<float, 2>> source_offset;

  // --- SIFT / ORB / AKAZE (OpenCV), ALIKE ---
  // Most features per image (SIFT, ORB, ALIKE; AKAZE keeps what it finds).
  int max_features = 4096;
  // Lowe's ratio test threshold on the two nearest neighbours.
  float ratio = 0.8f;

  // Throws rcm::Error naming the first bad field.
  void Check() const;
};

class Matcher {
 public:
  virtual ~Matcher() = default;
  // Matches two 8-bit images (grayscale or BGR; converted internally).
  // Throws rcm::Error on an empty image or one smaller than the method needs.
  // Safe to call from several threads on one matcher: RCM serialises the
  // calls (its network reuses workspaces), SIFT/ORB/AKAZE and ALIKE keep no
  // state.
  virtual Matches Match(const cv::Mat& image0, const cv::Mat& image1) = 0;
  // As Match, with image 0 the source where the method chooses one (RCM:
  // the view switcher overruled, Matches::switched false); methods without
  // a source/target split match as Match does.
  virtual Matches MatchWithSource0(const cv::Mat& image0, const cv::Mat& image1) {
    return Match(image0, image1);
  }
  virtual std::string Name() const = 0;
};

// Builds the matcher `options.method` names. Loads weights for RCM and ALIKE
// (options.weights, or DefaultWeightsPath; throws rcm::Error on a missing or
// mismatched file).
std::unique_ptr<Matcher> CreateMatcher(const MatcherOptions& options);

}  // namespace rcm
