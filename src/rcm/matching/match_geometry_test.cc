#include "rcm/matching/match_geometry.h"

#include <gtest/gtest.h>

#include <random>

#include "rcm/util/testing.h"

namespace rcm {
namespace {

// 60 matches under a known homography and 20 that are not.
Matches PlaneWithOutliers() {
  const cv::Matx33d H(1.1, 0.05, 12, -0.03, 0.95, -7, 1e-4, 2e-5, 1);
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.f, 600.f);
  Matches m;
  for (int i = 0; i < 80; ++i) {
    const float x = u(rng);
    const float y = u(rng);
    const cv::Vec3d q = H * cv::Vec3d(x, y, 1);
    m.points0.push_back({x, y});
    if (i < 60) {
      m.points1.push_back({static_cast<float>(q[0] / q[2]), static_cast<float>(q[1] / q[2])});
    } else {
      const float x1 = u(rng);
      const float y1 = u(rng);
      m.points1.push_back({x1, y1});
    }
    m.confidence.push_back(1.f);
  }
  return m;
}

TEST(FitMatchModel, HomographyFindsThePlaneAndItsInliers) {
  const Matches m = PlaneWithOutliers();
  const MatchModelFit fit = FitMatchModel(m, GeometryModel::kHomography, 3.0);
  ASSERT_TRUE(fit.success);
  ASSERT_EQ(fit.inliers.size(), m.size());
  for (int i = 0; i < 60; ++i) EXPECT_TRUE(fit.inliers[i]) << i;
  EXPECT_GE(fit.num_inliers, 60);
  EXPECT_LE(fit.num_inliers, 62);  // a random outlier may land on the plane
  EXPECT_NEAR(fit.matrix(0, 2), 12.0, 0.1);
}

TEST(FitMatchModel, FundamentalKeepsThePlanesMatches) {
  const Matches m = PlaneWithOutliers();
  const MatchModelFit fit = FitMatchModel(m, GeometryModel::kFundamental, 1.0);
  ASSERT_TRUE(fit.success);
  int kept = 0;
  for (int i = 0; i < 60; ++i) kept += fit.inliers[i] ? 1 : 0;
  EXPECT_GE(kept, 55);
}

TEST(FitMatchModel, TooFewOrNoMatchesFailWithNoInliers) {
  Matches few = PlaneWithOutliers();
  few.points0.resize(3);
  few.points1.resize(3);
  few.confidence.resize(3);
  const MatchModelFit fit = FitMatchModel(few, GeometryModel::kHomography, 3.0);
  EXPECT_FALSE(fit.success);
  EXPECT_EQ(fit.inliers, std::vector<char>(3, 0));
  EXPECT_EQ(fit.num_inliers, 0);
  EXPECT_TRUE(FitMatchModel(Matches{}, GeometryModel::kFundamental, 1.0).inliers.empty());
  testing::ExpectError([] { FitMatchModel(Matches{}, GeometryModel::kHomography, 0.0); },
                       "threshold must be > 0");
  const Matches m = PlaneWithOutliers();
  const MatchModelFit none = FitMatchModel(m, GeometryModel::kNone, 3.0);
  EXPECT_FALSE(none.success);
  EXPECT_TRUE(none.inliers.empty());
}

TEST(FitMatchModel, ModelNamesRoundTrip) {
  for (GeometryModel g :
       {GeometryModel::kNone, GeometryModel::kHomography, GeometryModel::kFundamental}) {
    EXPECT_EQ(FindGeometryModel(GeometryModelName(g)), g);
  }
  EXPECT_FALSE(FindGeometryModel("affine").has_value());
}

}  // namespace
}  // namespace rcm
