#include "rcm/eval/homography_benchmark.h"

#include <cmath>
#include <fstream>

#include <gtest/gtest.h>

#include "rcm/eval/runner.h"
#include "rcm/eval/test_util.h"
#include "rcm/util/check.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

const cv::Matx33d kH2(1.1, 0.05, 12.0, -0.03, 0.95, -8.0, 1e-4, 2e-5, 1.0);
const cv::Matx33d kH3(0.8, 0.2, 30.0, -0.1, 0.9, 20.0, -2e-4, 1e-4, 1.0);

void WriteH(const fs::path& path, const cv::Matx33d& H) {
  std::ofstream out(path);
  for (int r = 0; r < 3; ++r) out << H(r, 0) << " " << H(r, 1) << " " << H(r, 2) << "\n";
}

// A sequence folder with 1.png, 2.png, 3.png (200 x 160 noise) and H_1_2, H_1_3.
fs::path MakeSequence(const fs::path& root, const std::string& name) {
  const fs::path dir = root / name;
  fs::create_directories(dir);
  for (int k = 1; k <= 3; ++k) {
    testing::WritePng((dir / (std::to_string(k) + ".png")).string(),
                      testing::NoiseImage(200, 160, k));
  }
  WriteH(dir / "H_1_2", kH2);
  WriteH(dir / "H_1_3", kH3);
  return dir;
}

// Matches a grid of image 1 through H exactly; `outliers` extra wrong ones.
Matches GroundTruthMatches(const cv::Matx33d& H, int outliers) {
  Matches m;
  for (int y = 5; y < 160; y += 15) {
    for (int x = 5; x < 200; x += 15) {
      const cv::Point2d w = WarpPoint(H, {double(x), double(y)});
      m.points0.push_back({float(x), float(y)});
      m.points1.push_back({float(w.x), float(w.y)});
    }
  }
  for (int i = 0; i < outliers; ++i) {
    m.points0.push_back({float(10 + i), 50.f});
    m.points1.push_back({float(150 - i), float(10 + 3 * i)});
  }
  m.confidence.assign(m.points0.size(), 1.f);
  return m;
}

TEST(HomographySequence, LoadsPairsInOrder) {
  const fs::path root = testing::TempDir("hseq_load");
  const fs::path dir = MakeSequence(root, "v_test");
  // k sorts numerically: add an H_1_10 whose image is missing.
  WriteH(dir / "H_1_10", kH2);
  const auto pairs = LoadHomographySequence(dir);
  ASSERT_EQ(pairs.size(), 3u);
  EXPECT_EQ(pairs[0].k, 2);
  EXPECT_EQ(pairs[1].k, 3);
  EXPECT_EQ(pairs[2].k, 10);
  EXPECT_EQ(pairs[0].Name(), "v_test/1-2");
  EXPECT_EQ(pairs[0].image0.filename(), "1.png");
  EXPECT_EQ(pairs[1].image1.filename(), "3.png");
  EXPECT_EQ(pairs[2].image1.filename(), "10.png");  // missing: fails to load later
  EXPECT_LT(cv::norm(pairs[1].H - kH3), 1e-6);
  EXPECT_EQ(SequenceSubset("v_test"), HomographySubset::kViewpoint);
  EXPECT_EQ(SequenceSubset("i_ajuntament"), HomographySubset::kIllumination);
  EXPECT_EQ(SequenceSubset("graf"), HomographySubset::kAll);
}

TEST(HomographySequence, ParentFoldersExpand) {
  const fs::path root = testing::TempDir("hseq_expand");
  MakeSequence(root, "b_seq");
  MakeSequence(root, "a_seq");
  fs::create_directories(root / ".hidden");
  const auto dirs = FindHomographySequences({root, root / "b_seq"});
  ASSERT_EQ(dirs.size(), 3u);
  EXPECT_EQ(dirs[0].filename(), "a_seq");
  EXPECT_EQ(dirs[1].filename(), "b_seq");
  EXPECT_EQ(dirs[2].filename(), "b_seq");
}

using testing::ErrorOf;

TEST(HomographySequence, BadFoldersAreClearErrors) {
  const fs::path root = testing::TempDir("hseq_bad");
  EXPECT_NE(ErrorOf([&] { FindHomographySequences({root / "nope"}); }).find("nope does not exist"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { FindHomographySequences({root}); }).find("holds no sequence"),
            std::string::npos);

  const fs::path no_ref = root / "no_ref";
  fs::create_directories(no_ref);
  WriteH(no_ref / "H_1_2", kH2);
  const std::string e1 = ErrorOf([&] { LoadHomographySequence(no_ref); });
  EXPECT_NE(e1.find("no_ref has no reference image 1.*"), std::string::npos) << e1;

  const fs::path no_h = root / "no_h";
  fs::create_directories(no_h);
  testing::WritePng((no_h / "1.png").string(), testing::NoiseImage(20, 20, 1));
  const std::string e2 = ErrorOf([&] { LoadHomographySequence(no_h); });
  EXPECT_NE(e2.find("no_h has no ground-truth file H_1_k"), std::string::npos) << e2;

  std::ofstream(no_h / "H_1_2") << "1 0 0\n0 1 0\n0 0\n";
  const std::string e3 = ErrorOf([&] { LoadHomographySequence(no_h); });
  EXPECT_NE(e3.find("H_1_2 holds 8 numbers"), std::string::npos) << e3;
  std::ofstream(no_h / "H_1_2") << "1 0 0\n0 1 x\n0 0 1\n";
  EXPECT_NE(ErrorOf([&] { LoadHomographySequence(no_h); }).find("'x' is not a number"),
            std::string::npos);
  std::ofstream(no_h / "H_1_2") << "0 0 0\n0 0 0\n0 0 1\n";
  EXPECT_NE(ErrorOf([&] { LoadHomographySequence(no_h); }).find("singular"), std::string::npos);
}

TEST(HomographyPair, GroundTruthMatchesScorePerfectly) {
  HomographyPair pair;
  pair.sequence = "s";
  pair.k = 2;
  pair.H = kH2;
  const Matches m = GroundTruthMatches(kH2, 0);
  const HomographyPairResult r = EvaluateHomographyPair(pair, m, {200, 160});
  EXPECT_FALSE(r.failed);
  EXPECT_EQ(r.num_matches, static_cast<int>(m.size()));
  ASSERT_TRUE(r.homography_found);
  EXPECT_LT(r.corner_error, 0.01);
  for (double v : r.mma) EXPECT_DOUBLE_EQ(v, 1.0);
}

TEST(HomographyPair, MmaCountsOutliersAndShifts) {
  HomographyPair pair;
  pair.H = cv::Matx33d::eye();
  Matches m;
  // Errors 0, 1.5, 4 and 20 px.
  for (double e : {0.0, 1.5, 4.0, 20.0}) {
    m.points0.push_back({10.f, 10.f});
    m.points1.push_back({float(10 + e), 10.f});
  }
  const HomographyPairResult r = EvaluateHomographyPair(pair, m, {100, 100});
  EXPECT_DOUBLE_EQ(r.mma[0], 0.25);  // <= 1 px
  EXPECT_DOUBLE_EQ(r.mma[1], 0.5);   // <= 2 px
  EXPECT_DOUBLE_EQ(r.mma[3], 0.75);  // <= 4 px (inclusive)
  EXPECT_DOUBLE_EQ(r.mma[9], 0.75);
  EXPECT_FALSE(r.homography_found);  // 4 identical points: degenerate
  EXPECT_TRUE(std::isinf(r.corner_error));

  const HomographyPairResult empty = EvaluateHomographyPair(pair, Matches{}, {100, 100});
  EXPECT_EQ(empty.num_matches, 0);
  EXPECT_DOUBLE_EQ(empty.mma[2], 0.0);
  EXPECT_TRUE(std::isinf(empty.corner_error));
}

TEST(HomographySummary, AccuracyMmaAndFailures) {
  std::vector<HomographyPairResult> results(4);
  results[0].corner_error = 0.5;
  results[1].corner_error = 2.0;
  results[2].corner_error = 4.0;
  results[3] = FailedHomographyPair(HomographyPair{}, "boom");
  for (int i = 0; i < 3; ++i) {
    results[i].mma.fill(0.8);
    results[i].num_matches = 100 * (i + 1);
    results[i].seconds = 1.0;
  }
  results[0].sequence = "i_a";
  results[1].sequence = "v_b";
  const HomographySummary s = SummarizeHomography(results);
  EXPECT_EQ(s.pairs, 4);
  EXPECT_EQ(s.failed, 1);
  EXPECT_DOUBLE_EQ(s.accuracy[0], 0.25);
  EXPECT_DOUBLE_EQ(s.accuracy[1], 0.5);
  EXPECT_DOUBLE_EQ(s.accuracy[2], 0.75);
  EXPECT_DOUBLE_EQ(s.mma[4], 0.6);  // the failed pair counts as 0
  EXPECT_DOUBLE_EQ(s.matches, 200.0);
  EXPECT_DOUBLE_EQ(s.seconds_per_pair, 1.0);
  const HomographySummary v = SummarizeHomography(results, HomographySubset::kViewpoint);
  EXPECT_EQ(v.pairs, 1);
  EXPECT_DOUBLE_EQ(v.accuracy[0], 0.0);
  EXPECT_DOUBLE_EQ(v.accuracy[1], 1.0);
  EXPECT_EQ(SummarizeHomography({}).pairs, 0);
}

TEST(RunHomographyEval, FailedImagesCountAndTheLogResumes) {
  const fs::path root = testing::TempDir("hrun");
  const fs::path dir = MakeSequence(root, "seq");
  fs::remove(dir / "3.png");
  std::ofstream(dir / "3.png") << "not a png";  // fails to load
  const auto pairs = LoadHomographySequence(dir);
  ASSERT_EQ(pairs.size(), 2u);

  testing::FakeMatcher matcher([&](const cv::Mat& a, const cv::Mat&) {
    EXPECT_EQ(a.type(), CV_8UC1);
    return GroundTruthMatches(kH2, 10);
  });
  const fs::path log_path = root / "results.jsonl";
  RunOptions run;
  run.label = "fake";
  run.settings = "s1";
  run.picture_pairs = 1;
  run.picture_dir = root / "pictures";
  std::vector<HomographyPairResult> results;
  {
    ResultsLog log(log_path, /*resume=*/false);
    run.log = &log;
    results = RunHomographyEval(matcher, pairs, HomographyOptions{}, run);
  }
  ASSERT_EQ(results.size(), 2u);
  EXPECT_FALSE(results[0].failed);
  EXPECT_LT(results[0].corner_error, 0.01);
  EXPECT_TRUE(results[1].failed);
  EXPECT_NE(results[1].error.find("3.png"), std::string::npos) << results[1].error;
  EXPECT_EQ(matcher.calls, 1);
  EXPECT_TRUE(fs::exists(root / "pictures" / "seq_1-2.png"));
  const HomographySummary s = SummarizeHomography(results);
  EXPECT_EQ(s.failed, 1);
  EXPECT_DOUBLE_EQ(s.accuracy[1], 0.5);

  // Resuming takes both pairs from the log: no matching.
  {
    ResultsLog log(log_path, /*resume=*/true);
    EXPECT_EQ(log.resumed(), 2);
    run.log = &log;
    const auto again = RunHomographyEval(matcher, pairs, HomographyOptions{}, run);
    EXPECT_EQ(matcher.calls, 1);
    ASSERT_EQ(again.size(), 2u);
    EXPECT_EQ(again[0].num_matches, results[0].num_matches);
    EXPECT_DOUBLE_EQ(again[0].corner_error, results[0].corner_error);
    EXPECT_TRUE(again[1].failed);
    EXPECT_TRUE(std::isinf(again[1].corner_error));
    // Other settings: not reused.
    run.settings = "s2";
    RunHomographyEval(matcher, pairs, HomographyOptions{}, run);
    EXPECT_EQ(matcher.calls, 2);
  }
  // A line cut short (interrupt) is skipped on resume.
  std::ofstream(log_path, std::ios::app) << "{\"benchmark\": \"homog";
  ResultsLog log(log_path, /*resume=*/true);
  EXPECT_EQ(log.resumed(), 4);  // two pairs under each of two settings
}

}  // namespace
}  // namespace rcm
