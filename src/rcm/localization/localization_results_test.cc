// rcm localize's results file and log records (localization_results.h):
// what is written reads back, and a bad results file is refused by line.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "rcm/localization/localization_results.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;
using testing::ExpectError;

class ResultsFileTest : public testing::TempDirTest {
 protected:
  std::string Write(const std::string& name, const std::string& text) {
    std::ofstream(Dir(name)) << text;
    return Dir(name);
  }
};

// A query turned 90 degrees about y and moved: its rotation and position
// survive the file's 17 digits; an unlocalised query has no line.
TEST_F(ResultsFileTest, WrittenPosesReadBack) {
  QueryLocalization a;
  a.name = "sub/a.png";
  a.localized = true;
  a.pose.R = QuaternionToRotation(std::sqrt(0.5), 0, std::sqrt(0.5), 0);
  a.pose.t = {0.25, -1.5, 3.0};
  QueryLocalization b;
  b.name = "b.png";
  b.failure = "too few 2D-3D correspondences";
  WriteLocalizationResults(Dir("results.txt"), {a, b});
  EXPECT_FALSE(fs::exists(Dir("results.txt.part")));
  const auto read = ReadLocalizationResults(Dir("results.txt"));
  ASSERT_EQ(read.size(), 1u);
  EXPECT_EQ(read[0].name, "sub/a.png");
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(read[0].pose.R[r][c], a.pose.R[r][c], 1e-12);
    EXPECT_DOUBLE_EQ(read[0].pose.t[r], a.pose.t[r]);
  }
}

TEST_F(ResultsFileTest, BadLinesAreRefusedWithTheirNumber) {
  ExpectError([&] { ReadLocalizationResults(Dir("none.txt")); }, "does not exist");
  ExpectError([&] { ReadLocalizationResults(Write("r.txt", "a.png 1 0 0 0 1 2\n")); },
              "line 1: expected NAME QW QX QY QZ TX TY TZ, got 7 fields");
  ExpectError([&] { ReadLocalizationResults(Write("r.txt", "# c\na.png 1 0 0 0 1 2 x\n")); },
              "line 2: 'x' is not a finite number");
  ExpectError([&] { ReadLocalizationResults(Write("r.txt", "a.png 0 0 0 0 1 2 3\n")); },
              "line 1: zero quaternion");
  ExpectError([&] {
    ReadLocalizationResults(Write("r.txt", "a.png 1 0 0 0 1 2 3\na.png 1 0 0 0 1 2 3\n"));
  }, "line 2: query a.png is listed twice");
}

// The log record is what --resume continues from: every field comes back.
TEST(QueryLocalizationJson, RecordsReadBack) {
  QueryLocalization r;
  r.name = "q.png";
  r.localized = true;
  r.pose.R = QuaternionToRotation(0.9, 0.1, -0.3, 0.2);
  r.pose.t = {1, 2, 3};
  r.retrieved = {"m0.png", "m1.png"};
  r.matches = 812, r.correspondences = 301, r.refined = 250, r.inliers = 144;
  r.refinement_views = 2, r.refinement_pairs = 410, r.zoomed = 1;
  r.seconds = 4.5;
  r.stages.retrieval = 0.1, r.stages.extraction = 1.2, r.stages.matching = 2.3;
  r.stages.alignment = 0.4, r.stages.pose = 0.5;
  r.retried_full_size = true;
  r.first_failure = "too few inliers";
  const QueryLocalization back = QueryLocalizationFromJson("q.png", ToJson(r));
  EXPECT_TRUE(back.resumed);
  EXPECT_TRUE(back.localized);
  EXPECT_EQ(back.retrieved, r.retrieved);
  EXPECT_EQ(back.matches, 812);
  EXPECT_EQ(back.correspondences, 301);
  EXPECT_EQ(back.refined, 250);
  EXPECT_EQ(back.inliers, 144);
  EXPECT_EQ(back.refinement_views, 2);
  EXPECT_EQ(back.refinement_pairs, 410);
  EXPECT_EQ(back.zoomed, 1);
  EXPECT_DOUBLE_EQ(back.stages.Total(), r.stages.Total());
  EXPECT_DOUBLE_EQ(back.stages.matching, 2.3);
  EXPECT_TRUE(back.retried_full_size);
  EXPECT_EQ(back.first_failure, "too few inliers");
  for (int i = 0; i < 3; ++i) EXPECT_DOUBLE_EQ(back.pose.t[i], r.pose.t[i]);
  EXPECT_NEAR(back.pose.R[0][1], r.pose.R[0][1], 1e-12);

  QueryLocalization failed;
  failed.name = "f.png";
  failed.failure = "cannot read f.png";
  const QueryLocalization f = QueryLocalizationFromJson("f.png", ToJson(failed));
  EXPECT_FALSE(f.localized);
  EXPECT_EQ(f.failure, "cannot read f.png");
  // A record from before the stages (session 27): its pose seconds are the pose stage.
  nlohmann::json old = ToJson(failed);
  old.erase("stages");
  old["pose_seconds"] = 0.75;
  EXPECT_DOUBLE_EQ(QueryLocalizationFromJson("f.png", old).stages.pose, 0.75);
}

}  // namespace
}  // namespace rcm
