// Matches as OpenCV points for the geometry estimators, which refuse
// non-finite coordinates.
#pragma once

#include <cmath>
#include <vector>

#include <opencv2/core.hpp>

#include "rcm/matching/matches.h"

namespace rcm {

struct MatchPoints {
  std::vector<cv::Point2d> points0;
  std::vector<cv::Point2d> points1;
};

// The matches whose four coordinates are finite, in order; a match with a
// NaN or infinite coordinate is left out (callers still count it).
inline MatchPoints FiniteMatchPoints(const Matches& m) {
  MatchPoints out;
  out.points0.reserve(m.size());
  out.points1.reserve(m.size());
  for (std::size_t i = 0; i < m.size(); ++i) {
    const Point2f& a = m.points0[i];
    const Point2f& b = m.points1[i];
    if (std::isfinite(a.x) && std::isfinite(a.y) && std::isfinite(b.x) && std::isfinite(b.y)) {
      out.points0.emplace_back(a.x, a.y);
      out.points1.emplace_back(b.x, b.y);
    }
  }
  return out;
}

}  // namespace rcm
