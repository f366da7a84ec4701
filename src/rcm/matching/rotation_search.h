// Test-time rotation search: RCM's CNN features are not rotation invariant
// (training turns a view by at most 15 degrees), so a pair where one photo
// was taken sideways or upside down gets almost no right matches (cyprus,
// models/MODEL_CARD.md: the 16 pairs turned 90 or 180 degrees, a median 0 %
// right against 36 % for the upright ones). When the plain pass finds few
// epipolar inliers, match again with image 1 turned by quarter turns and keep
// the turn whose matches agree best with one epipolar geometry, its points
// mapped back into image 1 as given.
#pragma once

#include <memory>
#include <vector>

#include <opencv2/core.hpp>

#include "rcm/matching/matcher.h"
#include "rcm/matching/matches.h"

namespace rcm {

struct RotationSearchOptions {
  // Search only when the plain pass has fewer epipolar inliers than this, and
  // keep a turn only when it has at least this many; 0: never search (the
  // matcher alone).
  int below_inliers = 0;
  // Quarter turns counter-clockwise (numpy.rot90) of image 1 tried besides
  // the plain pass, each 1, 2 or 3.
  std::vector<int> quarter_turns = {1, 2, 3};
  // Epipolar distance (px, in the given images) below which a match counts
  // as an inlier of the fundamental matrix that scores a try.
  double inlier_threshold = 3.0;
  // A turned try replaces the plain pass only with more than this many times
  // its inliers: a fundamental matrix finds a few inliers in any match set,
  // and a weak right pass must not lose to a lucky wrong one.
  double min_gain = 1.5;
  // Throws rcm::Error naming the first bad field.
  void Check() const;
};

struct RotationSearchTry {
  int quarter_turns = 0;  // image 1 turned by this many quarter turns
  int matches = 0;
  int inliers = 0;        // of the fundamental matrix (0 with fewer than 8 matches)
};

// `image` turned by `quarter_turns` (0..3) quarter turns counter-clockwise.
cv::Mat TurnQuarterTurns(const cv::Mat& image, int quarter_turns);

// Maps points of an image turned by `quarter_turns` counter-clockwise back to
// the image as given, of `width` x `height` pixels (pixel centres at
// integers): one quarter turn took (x, y) to (y, width - 1 - x).
void MapPointsFromTurned(std::vector<Point2f>& points, int quarter_turns, int width, int height);

// Runs `matcher` on (image0, image1); with fewer than below_inliers epipolar
// inliers, again on image1 turned by each of quarter_turns, and returns the
// turned try with the most inliers when it has at least below_inliers and more
// than min_gain times the plain pass's, else the plain pass; points in the given images' pixels and
// Matches::quarter_turns saying which turn they come from. `tries`, when
// given, receives every try (one, the plain pass, when it did not search).
Matches MatchWithRotationSearch(Matcher& matcher, const cv::Mat& image0, const cv::Mat& image1,
                                const RotationSearchOptions& options,
                                std::vector<RotationSearchTry>* tries = nullptr);

// `inner` behind the Matcher interface with the search above.
std::unique_ptr<Matcher> CreateRotationSearchMatcher(std::unique_ptr<Matcher> inner,
                                                     RotationSearchOptions options);

}  // namespace rcm
