// How far two runs of a matcher agree (bf16 against float32, issue 20).
#pragma once

#include <cmath>

#include "rcm/matching/matches.h"

namespace rcm {

// The share of `reference`'s matches that `other` has too, with both points
// within `px` pixels (1 when `reference` is empty).
inline double SharedMatchShare(const Matches& reference, const Matches& other, double px) {
  if (reference.empty()) return 1.0;
  auto near = [px](const Point2f& a, const Point2f& b) {
    return std::hypot(a.x - b.x, a.y - b.y) <= px;
  };
  std::size_t found = 0;
  for (std::size_t i = 0; i < reference.size(); ++i) {
    for (std::size_t j = 0; j < other.size(); ++j) {
      if (near(reference.points0[i], other.points0[j]) &&
          near(reference.points1[i], other.points1[j])) {
        ++found;
        break;
      }
    }
  }
  return static_cast<double>(found) / reference.size();
}

}  // namespace rcm
