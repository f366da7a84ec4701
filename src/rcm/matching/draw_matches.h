// A picture of two images side by side with their matches: lines and end
// points coloured by confidence (red 0 -> yellow 0.5 -> green 1), or, when a
// robust fit's inliers are given, the inliers' lines green and the other
// matches' end points red, so that a glance says whether the match worked;
// the source keypoints as small dots, and a banner with the method, the
// counts and the view switcher's decision.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "rcm/matching/matches.h"

namespace rcm {

struct DrawMatchesOptions {
  // Written first in the banner, e.g. the method ("sift", "rcm").
  std::string title;
  // Most match lines drawn; beyond that an even subset is drawn (the banner
  // still gives the full count and says how many are shown). 0: all.
  int max_lines = 1000;
  // A robust fit's verdict per match (1: inlier), e.g. RANSAC's mask; empty:
  // colour by confidence. Given, inliers are drawn as green lines (at most
  // max_lines of them) and the rest as red end points without lines.
  std::vector<char> inliers;
  // What the inliers are of, for the banner ("homography, 3 px").
  std::string inlier_model;
  // Draw the source keypoints (image 1's when switched) as small blue dots.
  bool draw_keypoints = true;
  // Draw the match lines (otherwise only their end points).
  bool draw_lines = true;
  // Opacity of the lines over the images, in [0, 1].
  double line_opacity = 0.7;
  // Show the images in grey, slightly darkened, so the coloured matches
  // stand out on colourful scenes; false keeps the images' colours.
  bool gray_background = true;
  // Pixels of dark gap between the two images.
  int gap = 16;
  // The picture is shrunk (images and drawing alike) to at most this width;
  // 0: no limit.
  int max_width = 2400;

  // Throws rcm::Error naming the first bad field.
  void Check() const;
};

// Returns the 8-bit BGR picture. Images may be grey, BGR or BGRA, 8 or 16 bit,
// of different sizes (the shorter one is padded at the bottom). Points are in
// pixels of the given images. Throws rcm::Error on an empty image, matches
// whose arrays differ in length, or inliers not one per match. Non-finite points are skipped.
cv::Mat DrawMatches(const cv::Mat& image0, const cv::Mat& image1, const Matches& matches,
                    const DrawMatchesOptions& options = {});

// Red (0) -> yellow (0.5) -> green (1) as BGR; values are clamped to [0, 1].
cv::Scalar ConfidenceColor(float confidence);

}  // namespace rcm
