// Test helpers for the matching suites: checking matches against a known
// homography, and comparing two match sets exactly.
#pragma once

#include <cmath>
#include <cstddef>
#include <opencv2/core.hpp>

#include "rcm/matching/matches.h"

namespace rcm::testing {

// Fraction of matches within `tolerance` px of H * points0 (pixel-centre
// convention on both sides, as the Oxford homographies use).
inline double InlierFraction(const Matches& m, const cv::Matx33d& H, double tolerance) {
  if (m.empty()) return 0.0;
  int good = 0;
  for (std::size_t i = 0; i < m.size(); ++i) {
    const cv::Vec3d q = H * cv::Vec3d(m.points0[i].x, m.points0[i].y, 1.0);
    const double dx = q[0] / q[2] - m.points1[i].x, dy = q[1] / q[2] - m.points1[i].y;
    if (std::hypot(dx, dy) <= tolerance) ++good;
  }
  return static_cast<double>(good) / m.size();
}

// The same matches, confidences and number of source keypoints, bit for bit.
inline bool SameMatches(const Matches& a, const Matches& b) {
  if (a.size() != b.size() || a.source_keypoints.size() != b.source_keypoints.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (a.points0[i].x != b.points0[i].x || a.points0[i].y != b.points0[i].y ||
        a.points1[i].x != b.points1[i].x || a.points1[i].y != b.points1[i].y ||
        a.confidence[i] != b.confidence[i]) {
      return false;
    }
  }
  return true;
}

}  // namespace rcm::testing
