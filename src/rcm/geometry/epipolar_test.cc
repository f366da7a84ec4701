#include "rcm/geometry/epipolar.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>

#include "rcm/geometry/pose_error.h"
#include "rcm/util/check.h"

namespace rcm {
namespace {

const cv::Matx33d kK0(920, 0, 507, 0, 922, 336, 0, 0, 1);
const cv::Matx33d kK1(800, 0, 400, 0, 810, 300, 0, 0, 1);

struct Scene {
  cv::Matx33d R;
  cv::Vec3d t;
  std::vector<cv::Point2d> p0, p1;  // pixels
};

cv::Point2d Project(const cv::Matx33d& K, const cv::Vec3d& X) {
  const cv::Vec3d x = K * X;
  return {x[0] / x[2], x[1] / x[2]};
}

// Random 3D points in front of camera 0, seen by camera 1 at X1 = R X0 + t.
Scene MakeScene(int n, double noise_px, unsigned seed) {
  Scene s;
  cv::Rodrigues(cv::Vec3d(0.05, -0.2, 0.03), s.R);
  s.t = cv::Vec3d(-1.0, 0.1, 0.2);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uxy(-3, 3), uz(4, 10);
  std::normal_distribution<double> gauss(0, noise_px > 0 ? noise_px : 1);
  while (static_cast<int>(s.p0.size()) < n) {
    const cv::Vec3d X0(uxy(rng), uxy(rng), uz(rng));
    const cv::Vec3d X1 = s.R * X0 + s.t;
    if (X1[2] <= 0.5) continue;
    cv::Point2d a = Project(kK0, X0), b = Project(kK1, X1);
    if (noise_px > 0) {
      a += cv::Point2d(gauss(rng), gauss(rng));
      b += cv::Point2d(gauss(rng), gauss(rng));
    }
    s.p0.push_back(a);
    s.p1.push_back(b);
  }
  return s;
}

TEST(RelativePose, ExactCorrespondencesGiveZeroError) {
  const Scene s = MakeScene(200, 0, 1);
  const RelativePoseResult r = EstimateRelativePose(s.p0, s.p1, kK0, kK1);
  ASSERT_TRUE(r.success);
  EXPECT_GE(r.num_inliers, 195);
  const PoseError e = ComputePoseError(s.R, s.t, r.R, r.t);
  EXPECT_LT(e.rotation_deg, 1e-3);
  EXPECT_LT(e.translation_deg, 1e-3);
  EXPECT_NEAR(cv::norm(r.t), 1.0, 1e-9);
  // The estimated direction is the true one, not its opposite (cheirality).
  EXPECT_GT(r.t.dot(s.t), 0.0);
}

TEST(RelativePose, NoiseAndOutliersGiveSmallError) {
  Scene s = MakeScene(400, 0.5, 2);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0, 800);
  for (int i = 0; i < 100; ++i) {
    s.p0.emplace_back(u(rng), u(rng));
    s.p1.emplace_back(u(rng), u(rng));
  }
  RelativePoseOptions options;
  const RelativePoseResult r = EstimateRelativePose(s.p0, s.p1, kK0, kK1, options);
  ASSERT_TRUE(r.success);
  const PoseError e = ComputePoseError(s.R, s.t, r.R, r.t);
  EXPECT_LT(e.max(), 2.0);
  ASSERT_EQ(r.inliers.size(), s.p0.size());
  int outliers_kept = 0;
  for (int i = 400; i < 500; ++i) outliers_kept += r.inliers[i];
  EXPECT_LT(outliers_kept, 10);

  const RelativePoseResult again = EstimateRelativePose(s.p0, s.p1, kK0, kK1, options);
  EXPECT_EQ(cv::norm(again.R - r.R), 0.0);  // seeded: repeatable

  options.ransac.seed = 3;  // other samples, as good a pose, mask in the caller's order
  const RelativePoseResult seeded = EstimateRelativePose(s.p0, s.p1, kK0, kK1, options);
  ASSERT_TRUE(seeded.success);
  EXPECT_LT(ComputePoseError(s.R, s.t, seeded.R, seeded.t).max(), 2.0);
  EXPECT_GT(cv::norm(seeded.E - r.E), 0.0);
  int seeded_outliers = 0;
  for (int i = 400; i < 500; ++i) seeded_outliers += seeded.inliers[i];
  EXPECT_LT(seeded_outliers, 10);
  options.ransac.seed = 0;

  options.ransac.method = RobustMethod::kMagsac;
  const RelativePoseResult magsac = EstimateRelativePose(s.p0, s.p1, kK0, kK1, options);
  ASSERT_TRUE(magsac.success);
  EXPECT_LT(ComputePoseError(s.R, s.t, magsac.R, magsac.t).max(), 2.0);
}

TEST(RelativePose, FiveExactPointsGiveSeveralCandidates) {
  // Five points: OpenCV returns every solution of the five-point solver stacked;
  // each is split off, and the true pose is among them.
  const Scene s = MakeScene(5, 0, 3);
  const EssentialResult e = EstimateEssential(s.p0, s.p1, kK0, kK1);
  ASSERT_TRUE(e.success);
  EXPECT_GT(e.candidates.size(), 1u);
  const cv::Matx33d E_true = EssentialFromPose(s.R, s.t) * (1.0 / cv::norm(s.t));
  double best = 1e9;
  for (const cv::Matx33d& E : e.candidates) {
    const double scale = cv::norm(E);
    best = std::min({best, cv::norm(E * (1 / scale) - E_true * (1 / cv::norm(E_true))),
                     cv::norm(E * (1 / scale) + E_true * (1 / cv::norm(E_true)))});
  }
  EXPECT_LT(best, 1e-6);
  const RelativePoseResult r = EstimateRelativePose(s.p0, s.p1, kK0, kK1);
  ASSERT_TRUE(r.success);
  EXPECT_EQ(r.num_inliers, 5);  // the winner has all five points in front
}

TEST(RelativePose, DegenerateInputFailsWithoutThrowing) {
  EXPECT_FALSE(EstimateRelativePose({}, {}, kK0, kK1).success);
  const Scene s = MakeScene(4, 0, 4);
  EXPECT_FALSE(EstimateRelativePose(s.p0, s.p1, kK0, kK1).success);
  EXPECT_FALSE(EstimateEssential(s.p0, s.p1, kK0, kK1).success);
}

TEST(RelativePose, BadInputThrows) {
  const Scene s = MakeScene(10, 0, 6);
  std::vector<cv::Point2d> short1(s.p1.begin(), s.p1.begin() + 9);
  EXPECT_THROW(EstimateRelativePose(s.p0, short1, kK0, kK1), Error);
  cv::Matx33d bad_K = kK0;
  bad_K(0, 0) = 0;
  try {
    EstimateRelativePose(s.p0, s.p1, bad_K, kK1);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("K0 must have positive focal lengths"),
              std::string::npos);
  }
  RelativePoseOptions options;
  options.ransac.confidence = 1.5;
  EXPECT_THROW(EstimateRelativePose(s.p0, s.p1, kK0, kK1, options), Error);
}

TEST(Fundamental, ExactAndNoisyCorrespondences) {
  const Scene s = MakeScene(200, 0, 7);
  const FundamentalResult r = EstimateFundamental(s.p0, s.p1);
  ASSERT_TRUE(r.success);
  EXPECT_GE(r.num_inliers, 195);
  for (double e : SampsonErrors(s.p0, s.p1, r.F)) EXPECT_LT(e, 1e-6);

  const Scene noisy = MakeScene(300, 0.5, 8);
  const FundamentalResult rn = EstimateFundamental(noisy.p0, noisy.p1);
  ASSERT_TRUE(rn.success);
  // Against the true F, the clean points of the same scene have small error.
  const Scene clean = MakeScene(300, 0, 8);
  double mean = 0;
  for (double e : SampsonErrors(clean.p0, clean.p1, rn.F)) mean += std::sqrt(e) / 300;
  EXPECT_LT(mean, 1.0);

  EXPECT_FALSE(EstimateFundamental(std::vector<cv::Point2d>(s.p0.begin(), s.p0.begin() + 7),
                                   std::vector<cv::Point2d>(s.p1.begin(), s.p1.begin() + 7))
                   .success);
  EXPECT_THROW(EstimateFundamental(s.p0, {}), Error);
}

TEST(EpipolarErrors, ZeroForTrueGeometryAndKnownForOffsets) {
  const Scene s = MakeScene(50, 0, 9);
  const cv::Matx33d E = EssentialFromPose(s.R, s.t);
  const auto x0 = NormalizePoints(s.p0, kK0);
  const auto x1 = NormalizePoints(s.p1, kK1);
  for (double e : SymmetricEpipolarErrors(x0, x1, E)) EXPECT_LT(e, 1e-20);
  for (double e : SampsonErrors(x0, x1, E)) EXPECT_LT(e, 1e-20);
  const cv::Matx33d F = FundamentalFromPose(kK0, kK1, s.R, s.t);
  for (double e : SymmetricEpipolarErrors(s.p0, s.p1, F)) EXPECT_LT(e, 1e-12);

  // Pure x translation: epipolar lines are horizontal (y1 = y0). A point
  // moved by d vertically is d from its line in both images:
  // symmetric = 2 d^2, Sampson = d^2 / 2.
  const cv::Matx33d Ex = EssentialFromPose(cv::Matx33d::eye(), {1, 0, 0});
  const std::vector<cv::Point2d> a{{0.1, 0.2}}, b{{0.5, 0.2 + 0.01}};
  EXPECT_NEAR(SymmetricEpipolarErrors(a, b, Ex)[0], 2 * 1e-4, 1e-12);
  EXPECT_NEAR(SampsonErrors(a, b, Ex)[0], 0.5 * 1e-4, 1e-12);
  // Degenerate lines give infinity.
  EXPECT_TRUE(std::isinf(SymmetricEpipolarErrors(a, b, cv::Matx33d::zeros())[0]));
  EXPECT_TRUE(SymmetricEpipolarErrors({}, {}, E).empty());
  EXPECT_THROW(SampsonErrors(a, {}, E), Error);
}

TEST(NormalizePoints, InvertsK) {
  const auto x = NormalizePoints({{507, 336}, {507 + 920, 336 + 922 * 2}}, kK0);
  EXPECT_NEAR(x[0].x, 0, 1e-12);
  EXPECT_NEAR(x[0].y, 0, 1e-12);
  EXPECT_NEAR(x[1].x, 1, 1e-12);
  EXPECT_NEAR(x[1].y, 2, 1e-12);
  cv::Matx33d bad = kK0;
  bad(2, 2) = 2;
  EXPECT_THROW(NormalizePoints({}, bad), Error);
}

}  // namespace
}  // namespace rcm
