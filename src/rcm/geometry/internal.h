// Helpers shared by the geometry sources (not part of the public API).
#pragma once

#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "rcm/util/check.h"

namespace rcm::internal {

// Throws rcm::Error when the lists differ in length or a point is not finite.
inline void CheckCorrespondences(const std::vector<cv::Point2d>& points0,
                                 const std::vector<cv::Point2d>& points1, const char* where) {
  RCM_CHECK(points0.size() == points1.size(), where, ": ", points0.size(),
            " points in image 0 but ", points1.size(), " in image 1");
  for (std::size_t i = 0; i < points0.size(); ++i) {
    RCM_CHECK(std::isfinite(points0[i].x) && std::isfinite(points0[i].y) &&
                  std::isfinite(points1[i].x) && std::isfinite(points1[i].y),
              where, ": correspondence ", i, " is not finite");
  }
}

// An OpenCV N x 1 (or 1 x N) uint8 mask as a vector of 0/1; all ones when the
// mask is empty.
inline std::vector<char> MaskToVector(const cv::Mat& mask, std::size_t n) {
  std::vector<char> out(n, 1);
  if (mask.empty()) return out;
  const cv::Mat m = mask.reshape(1, 1);
  for (std::size_t i = 0; i < n && static_cast<int>(i) < m.cols; ++i) {
    out[i] = m.at<unsigned char>(0, static_cast<int>(i)) != 0;
  }
  return out;
}

// Checks that K is a finite camera matrix with positive focal lengths.
inline void CheckCameraMatrix(const cv::Matx33d& K, const char* name) {
  for (int i = 0; i < 9; ++i) RCM_CHECK(std::isfinite(K.val[i]), name, " is not finite");
  RCM_CHECK(K(0, 0) > 0 && K(1, 1) > 0, name, " must have positive focal lengths, got fx=",
            K(0, 0), " fy=", K(1, 1));
  RCM_CHECK(K(2, 0) == 0 && K(2, 1) == 0 && K(2, 2) == 1, name,
            " must have last row (0, 0, 1)");
}

}  // namespace rcm::internal
