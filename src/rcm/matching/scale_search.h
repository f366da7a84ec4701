// Test-time scale search: match once, then again with the larger-scale image
// shrunk by each of a few factors, and keep the try whose matches agree best
// with one epipolar geometry. RCM's coarse matching fails beyond about 3x
// (models/MODEL_CARD.md: the share of right matches falls from 0.58 at 2.6x
// to none at 5-6x although the view switcher picks the right source); a
// shrunk source brings such pairs back to the range it handles.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "rcm/matching/matcher.h"
#include "rcm/matching/matches.h"

namespace rcm {

struct ScaleSearchOptions {
  // Factors by which the larger-scale image is shrunk for the extra tries
  // (each > 1). Empty: one pass, the matcher alone.
  std::vector<double> factors;
  // Epipolar distance (px, in the given images) below which a match counts
  // as an inlier of the fundamental matrix that scores a try.
  double inlier_threshold = 3.0;
  // Shrink only the source image of the first pass (RCM: the view switcher's
  // larger-scale pick, Matches::switched); false shrinks each image in turn
  // (matchers without a switcher).
  bool shrink_source_only = true;
  // Search only when the first pass keeps fewer matches than this (0: always
  // search; needs factors). A first pass with many matches is kept as it is: the extra
  // passes can only replace it with one of more epipolar inliers, and a
  // fundamental matrix finds many inliers in a wrong match set too.
  int below_matches = 0;
  // The matcher's own resize (MatcherOptions::resize_long_side), done here
  // before the search so that a shrunk image stays shrunk: each image is
  // resized so its long side has this many pixels (0: kept), and the matcher
  // given must not resize.
  int resize_long_side = 0;
  // Throws rcm::Error naming the first bad field.
  void Check() const;
};

// "none" -> {}, else comma-separated factors > 1 ("2,4"); throws rcm::Error
// naming the value otherwise.
std::vector<double> ParseScaleFactors(const std::string& value);

struct ScaleSearchTry {
  double factor = 1.0;  // the larger-scale image was shrunk by this
  int image = 0;        // which image was shrunk (0 or 1; factor 1: none)
  int matches = 0;
  int inliers = 0;      // of the fundamental matrix (0 with fewer than 8 matches;
                        // -1: not counted, the first pass had below_matches)
};

// Runs `matcher` on (image0, image1) and on each shrunk version; returns the
// try with the most inliers (ties: the earlier, so the unshrunk pass wins
// ties), its points in the given images' pixels. `tries`, when given,
// receives every try.
Matches MatchWithScaleSearch(Matcher& matcher, const cv::Mat& image0, const cv::Mat& image1,
                             const ScaleSearchOptions& options,
                             std::vector<ScaleSearchTry>* tries = nullptr);

// `inner` behind the Matcher interface with the search above.
std::unique_ptr<Matcher> CreateScaleSearchMatcher(std::unique_ptr<Matcher> inner,
                                                  ScaleSearchOptions options);

}  // namespace rcm
