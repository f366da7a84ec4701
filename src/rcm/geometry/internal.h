// Helpers shared by the geometry sources (not part of the public API).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "rcm/geometry/absolute_pose.h"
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

// Throws rcm::Error, `where` first ("absolute pose:"), when the lists differ
// in length or a 2D-3D correspondence is not finite.
inline void CheckCorrespondences2D3D(const std::vector<cv::Point2d>& points2d,
                                     const std::vector<cv::Point3d>& points3d,
                                     const std::string& where) {
  RCM_CHECK(points2d.size() == points3d.size(), where, " ", points2d.size(),
            " image points but ", points3d.size(), " 3-D points");
  for (std::size_t i = 0; i < points2d.size(); ++i) {
    const auto& a = points2d[i];
    const auto& b = points3d[i];
    RCM_CHECK(std::isfinite(a.x) && std::isfinite(a.y) && std::isfinite(b.x) &&
                  std::isfinite(b.y) && std::isfinite(b.z),
              where, " correspondence ", i, " is not finite");
  }
}

// The camera matrix K of pinhole intrinsics.
inline cv::Matx33d CameraMatrix(const PinholeIntrinsics& k) {
  return {k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1};
}

// Throws rcm::Error, `where` first, unless the focal lengths are positive and
// every value is finite.
inline void CheckPinholeIntrinsics(const PinholeIntrinsics& k, const std::string& where) {
  RCM_CHECK(k.fx > 0 && k.fy > 0 && std::isfinite(k.fx) && std::isfinite(k.fy) &&
                std::isfinite(k.cx) && std::isfinite(k.cy),
            where, " intrinsics need positive finite focal lengths, got fx ", k.fx, " fy ", k.fy,
            " cx ", k.cx, " cy ", k.cy);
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

// The order in which correspondences go to OpenCV for RansacOptions::seed:
// identity for 0, else a permutation drawn from std::mt19937(seed).
inline std::vector<int> SeededOrder(std::size_t n, int seed) {
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  if (seed != 0) {
    std::mt19937 rng(static_cast<std::mt19937::result_type>(seed));
    std::shuffle(order.begin(), order.end(), rng);
  }
  return order;
}

// points[order[i]] for each i.
inline std::vector<cv::Point2d> Reorder(const std::vector<cv::Point2d>& points,
                                        const std::vector<int>& order) {
  std::vector<cv::Point2d> out(order.size());
  for (std::size_t i = 0; i < order.size(); ++i) out[i] = points[order[i]];
  return out;
}

// A mask over reordered correspondences, back in the original order.
inline std::vector<char> MaskInOriginalOrder(const cv::Mat& mask, const std::vector<int>& order) {
  const std::vector<char> shuffled = MaskToVector(mask, order.size());
  std::vector<char> out(order.size(), 0);
  for (std::size_t i = 0; i < order.size(); ++i) out[order[i]] = shuffled[i];
  return out;
}

}  // namespace rcm::internal
