#include "rcm/geometry/homography.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "rcm/util/check.h"

namespace rcm {
namespace {

const cv::Matx33d kH(0.9, 0.3, -40.0,  //
                     -0.18, 0.94, 150.0,  //
                     2e-4, -1.6e-5, 1.0);

// Points spread over an 800 x 640 image and their images under H.
void MakeCorrespondences(const cv::Matx33d& H, int n, double noise, unsigned seed,
                         std::vector<cv::Point2d>* p0, std::vector<cv::Point2d>* p1) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(0, 799), uy(0, 639);
  std::normal_distribution<double> gauss(0, noise > 0 ? noise : 1);
  for (int i = 0; i < n; ++i) {
    const cv::Point2d a(ux(rng), uy(rng));
    cv::Point2d b = WarpPoint(H, a);
    if (noise > 0) b += cv::Point2d(gauss(rng), gauss(rng));
    p0->push_back(a);
    p1->push_back(b);
  }
}

TEST(Homography, ExactCorrespondencesGiveZeroCornerError) {
  std::vector<cv::Point2d> p0, p1;
  MakeCorrespondences(kH, 100, 0, 1, &p0, &p1);
  const HomographyResult r = EstimateHomography(p0, p1);
  ASSERT_TRUE(r.success);
  EXPECT_EQ(r.num_inliers, 100);
  // OpenCV fits in single precision: zero up to float rounding.
  EXPECT_LT(CornerError(kH, r.H, 800, 640), 1e-4);
}

TEST(Homography, NoiseAndOutliersGiveSmallError) {
  std::vector<cv::Point2d> p0, p1;
  MakeCorrespondences(kH, 300, 0.5, 2, &p0, &p1);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0, 700);
  for (int i = 0; i < 150; ++i) {  // a third outliers
    p0.emplace_back(u(rng), u(rng));
    p1.emplace_back(u(rng), u(rng));
  }
  HomographyOptions options;
  const HomographyResult r = EstimateHomography(p0, p1, options);
  ASSERT_TRUE(r.success);
  EXPECT_LT(CornerError(kH, r.H, 800, 640), 1.0);
  EXPECT_GE(r.num_inliers, 290);
  EXPECT_LE(r.num_inliers, 320);
  ASSERT_EQ(r.inliers.size(), p0.size());

  // Same seed, same model.
  const HomographyResult again = EstimateHomography(p0, p1, options);
  EXPECT_EQ(cv::norm(again.H - r.H), 0.0);

  // Other seeds shuffle the samples: a different but as good model, repeatably,
  // with the inlier mask still in the caller's order.
  options.ransac.seed = 7;
  const HomographyResult seeded = EstimateHomography(p0, p1, options);
  ASSERT_TRUE(seeded.success);
  EXPECT_GT(cv::norm(seeded.H - r.H), 0.0);
  EXPECT_EQ(cv::norm(EstimateHomography(p0, p1, options).H - seeded.H), 0.0);
  EXPECT_LT(CornerError(kH, seeded.H, 800, 640), 1.0);
  int outliers_kept = 0;
  for (std::size_t i = 300; i < p0.size(); ++i) outliers_kept += seeded.inliers[i];
  EXPECT_LT(outliers_kept, 10);
  options.ransac.seed = -1;
  EXPECT_THROW(EstimateHomography(p0, p1, options), Error);
  options.ransac.seed = 0;

  options.ransac.method = RobustMethod::kMagsac;
  const HomographyResult magsac = EstimateHomography(p0, p1, options);
  ASSERT_TRUE(magsac.success);
  EXPECT_LT(CornerError(kH, magsac.H, 800, 640), 1.0);
}

TEST(Homography, DegenerateInputFailsWithoutThrowing) {
  EXPECT_FALSE(EstimateHomography({}, {}).success);
  std::vector<cv::Point2d> p0{{0, 0}, {10, 0}, {0, 10}};
  EXPECT_FALSE(EstimateHomography(p0, p0).success);
  // Collinear points.
  std::vector<cv::Point2d> line;
  for (int i = 0; i < 10; ++i) line.emplace_back(i, 2 * i);
  EXPECT_FALSE(EstimateHomography(line, line).success);
}

TEST(Homography, BadInputThrows) {
  std::vector<cv::Point2d> p0(5, {1, 1}), p1(4, {1, 1});
  EXPECT_THROW(EstimateHomography(p0, p1), Error);
  p1.resize(5);
  p1[2].x = std::nan("");
  try {
    EstimateHomography(p0, p1);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("correspondence 2 is not finite"), std::string::npos);
  }
  HomographyOptions bad;
  bad.ransac.threshold = -1;
  EXPECT_THROW(bad.Check(), Error);
  EXPECT_THROW(EstimateHomography({}, {}, bad), Error);
}

TEST(Homography, CornerErrorOfAShift) {
  const cv::Matx33d shift(1, 0, 3, 0, 1, 4, 0, 0, 1);
  EXPECT_DOUBLE_EQ(CornerError(cv::Matx33d::eye(), shift, 100, 50), 5.0);
  EXPECT_DOUBLE_EQ(CornerError(kH, kH, 100, 50), 0.0);
  EXPECT_THROW(CornerError(kH, kH, 0, 50), Error);
  const auto c = ImageCorners(100, 50);
  ASSERT_EQ(c.size(), 4u);
  EXPECT_EQ(c[2], cv::Point2d(99, 49));
}

TEST(Homography, ReprojectionErrors) {
  std::vector<cv::Point2d> p0{{10, 20}, {30, 40}};
  std::vector<cv::Point2d> p1{WarpPoint(kH, p0[0]), WarpPoint(kH, p0[1]) + cv::Point2d(3, 4)};
  const auto e = ReprojectionErrors(p0, p1, kH);
  ASSERT_EQ(e.size(), 2u);
  EXPECT_NEAR(e[0], 0.0, 1e-9);
  EXPECT_NEAR(e[1], 5.0, 1e-9);
  EXPECT_TRUE(ReprojectionErrors({}, {}, kH).empty());
  EXPECT_THROW(ReprojectionErrors(p0, {}, kH), Error);
}

TEST(RobustMethod, ParseAndName) {
  EXPECT_EQ(ParseRobustMethod("ransac"), RobustMethod::kRansac);
  EXPECT_EQ(ParseRobustMethod("magsac"), RobustMethod::kMagsac);
  EXPECT_EQ(RobustMethodName(RobustMethod::kMagsac), "magsac");
  EXPECT_THROW(ParseRobustMethod("lmeds"), Error);
}

}  // namespace
}  // namespace rcm
