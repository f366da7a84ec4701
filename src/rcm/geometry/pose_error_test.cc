#include "rcm/geometry/pose_error.h"

#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>

#include "rcm/util/check.h"

namespace rcm {
namespace {

cv::Matx33d Rodrigues(const cv::Vec3d& r) {
  cv::Matx33d R;
  cv::Rodrigues(r, R);
  return R;
}

TEST(PoseError, KnownAngles) {
  const cv::Matx33d R = Rodrigues({0.1, -0.2, 0.3});
  EXPECT_NEAR(RotationError(R, R), 0.0, 1e-5);
  // 10 degrees more about some axis.
  const cv::Matx33d R2 = Rodrigues(cv::Vec3d(0, 0, 1) * (10 * M_PI / 180)) * R;
  EXPECT_NEAR(RotationError(R, R2), 10.0, 1e-6);

  const cv::Vec3d t(1, 0, 0);
  EXPECT_NEAR(TranslationError(t, {2, 0, 0}), 0.0, 1e-9);
  EXPECT_NEAR(TranslationError(t, {-3, 0, 0}), 0.0, 1e-9);  // sign is ambiguous
  EXPECT_NEAR(TranslationError(t, {1, 1, 0}), 45.0, 1e-9);
  EXPECT_NEAR(TranslationError(t, {-1, 1, 0}), 45.0, 1e-9);
  EXPECT_NEAR(TranslationError(t, {0, 1, 0}), 90.0, 1e-9);
  EXPECT_EQ(TranslationError({0, 0, 0}, {0, 1, 0}), 0.0);
  EXPECT_TRUE(std::isinf(TranslationError(t, {0, 0, 0})));

  const PoseError e = ComputePoseError(R, t, R2, {1, 1, 0});
  EXPECT_NEAR(e.rotation_deg, 10.0, 1e-6);
  EXPECT_NEAR(e.translation_deg, 45.0, 1e-9);
  EXPECT_NEAR(e.max(), 45.0, 1e-9);
  EXPECT_TRUE(std::isinf(PoseError::Failed().max()));
}

TEST(PoseAuc, MatchesSuperGluesDefinition) {
  // All errors zero: AUC 1 at every threshold.
  auto a = PoseAuc({0, 0, 0}, {5, 10});
  EXPECT_DOUBLE_EQ(a[0], 1.0);
  EXPECT_DOUBLE_EQ(a[1], 1.0);
  // One pair at error 2, the other failed (inf). Recall curve (0,0) (2,.5) (inf,1):
  // below the first error nothing is recalled; up to 5: 0.5 + 3 * 0.5 = 2 -> 0.4.
  const double inf = std::numeric_limits<double>::infinity();
  a = PoseAuc({inf, 2.0}, {1, 5, 10});
  EXPECT_DOUBLE_EQ(a[0], 0.0);
  EXPECT_DOUBLE_EQ(a[1], 0.4);
  EXPECT_DOUBLE_EQ(a[2], 0.45);
  // Errors 1, 2, 3, 4: up to 5, 0.125 + 0.375 + 0.625 + 0.875 + 1 = 3 -> 0.6.
  a = PoseAuc({4, 1, 3, 2}, {5, 2.5});
  EXPECT_DOUBLE_EQ(a[0], 0.6);
  // Up to 2.5: 0.125 + 0.375 + 0.5 * 0.5 = 0.75 -> 0.3.
  EXPECT_DOUBLE_EQ(a[1], 0.3);
  // An error equal to the threshold is cut off (numpy.searchsorted, side left).
  a = PoseAuc({5.0}, {5.0});
  EXPECT_DOUBLE_EQ(a[0], 0.0);
  EXPECT_EQ(PoseAuc({}, {5, 10}), std::vector<double>(2, 0.0));
  EXPECT_THROW(PoseAuc({1.0}, {0.0}), Error);
  EXPECT_THROW(PoseAuc({std::nan("")}, {5.0}), Error);
}

}  // namespace
}  // namespace rcm
