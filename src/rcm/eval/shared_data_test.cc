// The classical baselines on ../shared/data against the reference figures of
// shared/data/README.md (OpenCV 4.6): graf homography accuracy and
// strecha_entry_p10 pose AUC. Uses CreateMatcher, the matcher `rcm match
// --method sift` uses. Skips without RCM_SHARED_DIR.
#include <gtest/gtest.h>

#include "rcm/eval/homography_benchmark.h"
#include "rcm/eval/pose_benchmark.h"
#include "rcm/eval/runner.h"
#include "rcm/matching/matcher.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

std::unique_ptr<Matcher> Sift() {
  MatcherOptions options;
  options.method = MatcherMethod::kSift;  // 4096 features, ratio 0.8
  return CreateMatcher(options);
}

TEST(SharedData, SiftOnGrafMatchesTheReferenceAccuracy) {
  RCM_REQUIRE_SHARED_DIR();
  const auto dir = testing::SharedDir() / "data" / "homography" / "graf";
  const auto pairs = LoadHomographySequence(dir);
  ASSERT_EQ(pairs.size(), 5u);
  auto matcher = Sift();
  RunOptions run;
  run.label = "sift";
  const auto results = RunHomographyEval(*matcher, pairs, HomographyOptions{}, run);
  const HomographySummary s = SummarizeHomography(results);
  EXPECT_EQ(s.failed, 0);
  // Reference: acc 0.00 / 0.40 / 0.60. One pair either way is RANSAC noise.
  EXPECT_NEAR(s.accuracy[1], 0.40, 0.2 + 1e-9);
  EXPECT_NEAR(s.accuracy[2], 0.60, 0.2 + 1e-9);
  EXPECT_LE(s.accuracy[0], s.accuracy[1]);
  // The easy pair (1-2) is solved, the hardest (1-6) is not.
  EXPECT_LT(results[0].corner_error, 3.0);
  EXPECT_GT(results[4].corner_error, 5.0);
  EXPECT_GT(s.mma[2], 0.2);
  EXPECT_GT(s.matches, 100);
}

TEST(SharedData, SiftOnStrechaMatchesTheReferenceAuc) {
  RCM_REQUIRE_SHARED_DIR();
  const auto dir = testing::SharedDir() / "data" / "pose" / "strecha_entry_p10";
  const auto pairs = ReadPosePairs(dir / "pairs_with_gt.txt");
  ASSERT_EQ(pairs.size(), 24u);
  auto matcher = Sift();
  RunOptions run;
  run.label = "sift";
  const auto results = RunPoseEval(*matcher, pairs, dir / "images", 0, PoseEvalOptions{}, run);
  const PoseSummary s = SummarizePose(results);
  EXPECT_EQ(s.failed, 0);
  // Reference: AUC 89.6 / 94.8 / 97.4.
  EXPECT_NEAR(s.auc[1], 94.8, 3.0);
  EXPECT_NEAR(s.auc[0], 89.6, 5.0);
  EXPECT_NEAR(s.auc[2], 97.4, 2.0);
  EXPECT_GT(s.precision, 50.0);
}

}  // namespace
}  // namespace rcm
