// Real-data validation of a model in training (training_validation.h): the
// same figures as `rcm eval`, the baselines as reference lines, the cadence,
// and missing data named up front.
#include "rcm/eval/training_validation.h"

#include <gtest/gtest.h>

#include "rcm/eval/homography_benchmark.h"
#include "rcm/eval/runner.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

TEST(TrainingValidation, BenchmarkLabels) {
  EXPECT_EQ(BenchmarkLabel("data/homography/graf"), "graf");
  EXPECT_EQ(BenchmarkLabel("data/homography/graf/"), "graf");
  EXPECT_EQ(BenchmarkLabel("pose/strecha_entry_p10/pairs_with_gt.txt"), "strecha_entry_p10");
  EXPECT_EQ(BenchmarkLabel("pose/my-scene.v2/pairs.txt"), "my_scene_v2");
}

TEST(TrainingValidation, MissingDataIsNamedUpFront) {
  const std::string missing = (testing::TempDir("training_validation") / "missing").string();
  RealDataValidationOptions o;
  o.homography_dirs = {missing + "/graf"};
  o.baselines = {};
  testing::ExpectError([&] { RealDataValidation(o, 10); }, missing + "/graf");
  o.homography_dirs = {};
  o.pose_pairs = missing + "/pairs.txt";
  testing::ExpectError([&] { RealDataValidation(o, 10); }, "needs both a pairs file and an image root");
  o.pose_images = missing + "/images";
  testing::ExpectError([&] { RealDataValidation(o, 10); }, missing + "/images");
  o = {};
  o.baselines = {"rcm"};
  testing::ExpectError([&] { o.Check(); }, "not an OpenCV method");
}

TEST(TrainingValidation, GrafFiguresAreRcmEvalsAndRunOnTheirCadence) {
  RCM_REQUIRE_SHARED_DIR();
  RealDataValidationOptions o;
  o.homography_dirs = {testing::SharedDir() / "data" / "homography" / "graf"};
  o.baselines = {"orb"};
  o.every = 1000;
  o.max_keypoints = 256;
  const ValidationExtension ext = RealDataValidation(o, /*last_step=*/2500);
  EXPECT_EQ(ext.metric_names,
            (std::vector<std::string>{"graf_acc1", "graf_acc3", "graf_acc5", "graf_matches"}));
  EXPECT_EQ(ext.plotted, std::vector<std::string>{"graf_acc3"});
  // ORB's line is what `rcm eval homography graf --method orb` gives.
  MatcherOptions orb;
  orb.method = MatcherMethod::kOrb;
  auto matcher = CreateMatcher(orb);
  RunOptions run;
  const auto summary =
      SummarizeHomography(RunHomographyEval(*matcher, LoadHomographySequence(o.homography_dirs[0]),
                                            HomographyOptions{}, run));
  ASSERT_EQ(ext.reference_lines.size(), 1u);
  EXPECT_EQ(ext.reference_lines[0].first, "orb graf_acc3");
  EXPECT_DOUBLE_EQ(ext.reference_lines[0].second, summary.accuracy[1]);
  EXPECT_EQ(RealDataMetrics(*matcher, o).at("graf_acc3"), summary.accuracy[1]);

  // A model: figures at multiples of `every` and at the last step only.
  auto model = LoadRcmModel(
      (testing::SharedDir() / "parity" / "rcm_lite_random_weights.safetensors").string());
  EXPECT_TRUE(ext.evaluate_model(model, 500).empty());
  const auto m = ext.evaluate_model(model, 2500);
  for (const auto& name : ext.metric_names) EXPECT_TRUE(m.count(name)) << name;
  EXPECT_GE(m.at("graf_matches"), 0);
}

}  // namespace
}  // namespace rcm
