// Sub-pixel refinement of matches by image alignment: each match's point in
// the second image is moved so that the patch around it best matches the
// patch around its point in the first image (pyramidal Lucas-Kanade, a
// translation per window, started from the match; Bouguet 2000). RCM's
// matches come from a 1/8 cell and a fine window at 1/2 resolution; at the
// photo's own resolution a patch alignment is more precise where the views
// differ little, which is what localisation against nearby map views needs
// (docs/localization.md). A match whose alignment fails, moves farther than
// `max_shift` or does not track back to its first point keeps its point.
#pragma once

#include <vector>

#include <opencv2/core.hpp>

#include "rcm/matching/matches.h"

namespace rcm {

struct MatchRefinementOptions {
  // The alignment window, px (odd, >= 5).
  int window = 21;
  // Pyramid levels above the photo (0: the photo only).
  int pyramid_levels = 3;
  // A refined point farther than this from its start (px) is not taken.
  double max_shift = 8.0;
  // The refined point, aligned back to the first image, must land within
  // this of the first point (px): the forward-backward check.
  double max_back_error = 0.5;

  // Throws rcm::Error naming the first bad field.
  void Check() const;
};

struct MatchRefinementResult {
  // The refined points of the second image (the start where not refined).
  std::vector<Point2f> points1;
  // Whether each was refined.
  std::vector<bool> refined;
  int num_refined = 0;
};

// image0, image1: 8-bit grey photos (ReadGrayImage); points0[k] in image0
// matched to start1[k] in image1, rcm's pixels (both images' own).
// Non-finite points are kept as they are. Throws rcm::Error on empty images
// or points0 and start1 of different lengths.
MatchRefinementResult RefineMatches(const cv::Mat& image0, const cv::Mat& image1,
                                    const std::vector<Point2f>& points0,
                                    const std::vector<Point2f>& start1,
                                    const MatchRefinementOptions& options = {});

}  // namespace rcm
