// The result of matching two images: plain data, no library types, so that
// every layer (core, OpenCV tools, evaluation) speaks it.
#pragma once

#include <cstddef>
#include <vector>

namespace rcm {

struct Point2f {
  float x = 0.f;
  float y = 0.f;
};

// Correspondences between image 0 and image 1, in pixels of the images as the
// caller gave them (before any resizing the matcher does internally).
struct Matches {
  std::vector<Point2f> points0;   // match i in image 0
  std::vector<Point2f> points1;   // match i in image 1
  std::vector<float> confidence;  // match i's score in [0, 1] (RCM: coarse probability)

  // RCM only: whether the view switcher made image 1 the source (sparse) image.
  bool switched = false;
  // RCM only: switcher probabilities (p[0] = "switch").
  float switch_probability = 0.f;
  // Keypoints detected in the source image (image 1 if switched, else image 0),
  // in that image's caller pixels. Classical matchers: keypoints of image 0.
  std::vector<Point2f> source_keypoints;
  // The overlap zoom's enlargement of the target crop these matches come
  // from (rcm/matching/overlap_zoom.h); 1: the images as given.
  double zoom = 1.0;
  // The rotation search's turn of image 1 these matches come from, quarter
  // turns counter-clockwise (rcm/matching/rotation_search.h); their points
  // are in image 1 as given. 0: image 1 as given.
  int quarter_turns = 0;

  std::size_t size() const { return points0.size(); }
  bool empty() const { return points0.empty(); }
};

}  // namespace rcm
