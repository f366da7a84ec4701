#include "rcm/geometry/absolute_pose.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include <opencv2/calib3d.hpp>

#include "rcm/util/check.h"

namespace rcm {
namespace {

const PinholeIntrinsics kCamera{900, 900, 512, 384};

struct Scene {
  std::vector<cv::Point2d> x;
  std::vector<cv::Point3d> X;
  cv::Matx33d R;
  cv::Vec3d t;
};

// `n` points in a 10 m scene 5-15 m in front of the camera, seen with 1 px
// noise; a share `outliers` of them replaced by random image points.
Scene MakeScene(int n, double outliers, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> noise(0, 1.0);
  Scene s;
  cv::Mat R;
  cv::Rodrigues(cv::Vec3d(0.2, -0.4, 0.1), R);
  s.R = cv::Matx33d(R);
  s.t = cv::Vec3d(1.5, -0.5, 2.0);
  for (int i = 0; i < n; ++i) {
    // A point in the camera's frame, then in the world's: X = Rᵀ(c − t).
    const cv::Vec3d c(5 * u(rng), 4 * u(rng), 10 + 5 * u(rng));
    const cv::Vec3d X = s.R.t() * (c - s.t);
    cv::Point2d x(kCamera.fx * c[0] / c[2] + kCamera.cx, kCamera.fy * c[1] / c[2] + kCamera.cy);
    if (i < outliers * n) {
      x = cv::Point2d(512 + 512 * u(rng), 384 + 384 * u(rng));
    } else {
      x += cv::Point2d(noise(rng), noise(rng));
    }
    s.x.push_back(x);
    s.X.push_back(cv::Point3d(X[0], X[1], X[2]));
  }
  return s;
}

double RotationErrorDeg(const cv::Matx33d& a, const cv::Matx33d& b) {
  const cv::Matx33d d = a.t() * b;
  const double c = std::clamp((cv::trace(d) - 1) / 2, -1.0, 1.0);
  return std::acos(c) * 180 / M_PI;
}

double CentreError(const Scene& s, const AbsolutePoseResult& r) {
  const cv::Vec3d a = -(s.R.t() * s.t), b = -(r.R.t() * r.t);
  return cv::norm(a - b);
}

TEST(AbsolutePose, HalfOutliersAndOnePixelNoiseGiveTheTruePose) {
  for (uint64_t seed : {1, 2, 3}) {
    const Scene s = MakeScene(400, 0.5, seed);
    const AbsolutePoseResult r = EstimateAbsolutePose(s.x, s.X, kCamera);
    ASSERT_TRUE(r.success) << r.failure;
    EXPECT_LT(CentreError(s, r), 0.01) << "seed " << seed;
    EXPECT_LT(RotationErrorDeg(s.R, r.R), 0.1) << "seed " << seed;
    // The inliers are the 200 true points (outliers landing near the truth aside).
    int true_inliers = 0;
    for (int i = 200; i < 400; ++i) true_inliers += r.inliers[i];
    EXPECT_GE(true_inliers, 195);
    EXPECT_LT(r.num_inliers, 215);
  }
}

TEST(AbsolutePose, SameSeedSamePose) {
  const Scene s = MakeScene(200, 0.6, 7);
  AbsolutePoseOptions o;
  o.seed = 11;
  const auto a = EstimateAbsolutePose(s.x, s.X, kCamera, o);
  const auto b = EstimateAbsolutePose(s.x, s.X, kCamera, o);
  ASSERT_TRUE(a.success);
  EXPECT_EQ(a.inliers, b.inliers);
  EXPECT_EQ(a.iterations, b.iterations);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(a.t[i], b.t[i]);
}

TEST(AbsolutePose, TooFewCorrespondencesFailWithAReason) {
  const Scene s = MakeScene(8, 0.0, 3);
  const auto r = EstimateAbsolutePose(s.x, s.X, kCamera);
  EXPECT_FALSE(r.success);
  EXPECT_NE(r.failure.find("too few 2D-3D correspondences (8 < 12)"), std::string::npos)
      << r.failure;
  EXPECT_TRUE(r.inliers.empty());
}

TEST(AbsolutePose, OnlyOutliersFailWithAReason) {
  const Scene s = MakeScene(100, 1.0, 4);
  const auto r = EstimateAbsolutePose(s.x, s.X, kCamera);
  EXPECT_FALSE(r.success);
  EXPECT_NE(r.failure.find("too few inliers"), std::string::npos) << r.failure;
}

TEST(AbsolutePose, BadInputIsRefused) {
  const Scene s = MakeScene(20, 0.0, 5);
  auto x = s.x;
  x.pop_back();
  EXPECT_THROW(EstimateAbsolutePose(x, s.X, kCamera), Error);
  x = s.x;
  x[3].x = std::nan("");
  EXPECT_THROW(EstimateAbsolutePose(x, s.X, kCamera), Error);
  EXPECT_THROW(EstimateAbsolutePose(s.x, s.X, PinholeIntrinsics{0, 900, 512, 384}), Error);
  AbsolutePoseOptions o;
  o.min_inliers = 3;
  EXPECT_THROW(EstimateAbsolutePose(s.x, s.X, kCamera, o), Error);
}

}  // namespace
}  // namespace rcm
