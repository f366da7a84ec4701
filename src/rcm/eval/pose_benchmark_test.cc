#include "rcm/eval/pose_benchmark.h"

#include <cmath>
#include <fstream>
#include <random>

#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "rcm/eval/runner.h"
#include "rcm/eval/test_util.h"
#include "rcm/geometry/homography.h"
#include "rcm/util/check.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

const cv::Matx33d kK0(500, 0, 320, 0, 510, 240, 0, 0, 1);
const cv::Matx33d kK1(450, 0, 300, 0, 455, 250, 0, 0, 1);

cv::Matx44d MakeT(const cv::Vec3d& rvec, const cv::Vec3d& t) {
  cv::Matx33d R;
  cv::Rodrigues(rvec, R);
  cv::Matx44d T = cv::Matx44d::eye();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) T(r, c) = R(r, c);
    T(r, 3) = t[r];
  }
  return T;
}

cv::Point2d Project(const cv::Matx33d& K, const cv::Vec3d& X) {
  const cv::Vec3d x = K * X;
  return {x[0] / x[2], x[1] / x[2]};
}

cv::Vec3d Transform(const cv::Matx44d& T, const cv::Vec3d& X) {
  const cv::Vec4d Y = T * cv::Vec4d(X[0], X[1], X[2], 1.0);
  return {Y[0], Y[1], Y[2]};
}

// Exact matches of random 3D points seen by both cameras.
Matches SceneMatches(const cv::Matx33d& K0, const cv::Matx33d& K1, const cv::Matx44d& T, int n) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> uxy(-2, 2), uz(4, 8);
  Matches m;
  while (static_cast<int>(m.size()) < n) {
    const cv::Vec3d X(uxy(rng), uxy(rng), uz(rng));
    const cv::Vec3d Y = Transform(T, X);
    if (Y[2] < 1) continue;
    const cv::Point2d a = Project(K0, X), b = Project(K1, Y);
    m.points0.push_back({float(a.x), float(a.y)});
    m.points1.push_back({float(b.x), float(b.y)});
  }
  return m;
}

std::string PairLine(const std::string& a, const std::string& b, int rot0, int rot1,
                     const cv::Matx33d& K0, const cv::Matx33d& K1, const cv::Matx44d& T) {
  std::ostringstream os;
  os.precision(12);
  os << a << " " << b << " " << rot0 << " " << rot1;
  for (double v : K0.val) os << " " << v;
  for (double v : K1.val) os << " " << v;
  for (double v : T.val) os << " " << v;
  return os.str();
}

using testing::ErrorOf;

TEST(PosePairs, ReadsSuperGlueFormat) {
  const fs::path dir = testing::TempDir("pairs_read");
  const cv::Matx44d T = MakeT({0.1, 0.2, 0.0}, {1, 0, 0});
  {
    std::ofstream out(dir / "pairs.txt");
    out << "# comment\n\n" << PairLine("a.png", "sub/b.png", 0, 3, kK0, kK1, T) << "\n";
  }
  const auto pairs = ReadPosePairs(dir / "pairs.txt");
  ASSERT_EQ(pairs.size(), 1u);
  EXPECT_EQ(pairs[0].name1, "sub/b.png");
  EXPECT_EQ(pairs[0].rot1, 3);
  EXPECT_EQ(pairs[0].line, 3);
  EXPECT_EQ(pairs[0].K1, kK1);
  EXPECT_LT(cv::norm(pairs[0].T_0to1 - T), 1e-9);
  EXPECT_EQ(pairs[0].Name(), "a.png sub/b.png");
}

TEST(PosePairs, WrittenPairsReadBackExactly) {
  const fs::path dir = testing::TempDir("pairs_write");
  PosePair p;
  p.name0 = "a.png";
  p.name1 = "sub/b.png";
  p.rot1 = 2;
  p.K0 = kK0;
  p.K1 = kK1;
  p.T_0to1 = MakeT({0.1, -0.2, 1.0 / 3.0}, {1, 0.5, -0.25});
  WritePosePairs(dir / "pairs.txt", {p, p});
  const auto pairs = ReadPosePairs(dir / "pairs.txt");
  ASSERT_EQ(pairs.size(), 2u);
  EXPECT_EQ(pairs[1].Name(), "a.png sub/b.png");
  EXPECT_EQ(pairs[1].rot1, 2);
  EXPECT_EQ(pairs[1].K0, kK0);
  EXPECT_EQ(pairs[1].T_0to1, p.T_0to1);  // exact: 17 digits
  p.name1 = "b c.png";
  EXPECT_NE(ErrorOf([&] { WritePosePairs(dir / "bad.txt", {p}); }).find("holds whitespace"),
            std::string::npos);
  EXPECT_FALSE(fs::exists(dir / "bad.txt"));
}

TEST(PosePairs, BadLinesNameFileAndLine) {
  const fs::path dir = testing::TempDir("pairs_bad");
  const cv::Matx44d T = MakeT({0, 0, 0}, {1, 0, 0});
  const std::string good = PairLine("a.png", "b.png", 0, 0, kK0, kK1, T);
  auto write = [&](const std::string& third) {
    std::ofstream(dir / "p.txt") << good << "\n" << good << "\n" << third << "\n";
    return ErrorOf([&] { ReadPosePairs(dir / "p.txt"); });
  };
  std::string e = write(good.substr(0, good.rfind(' ')));
  EXPECT_NE(e.find("p.txt line 3: 37 fields, expected 38"), std::string::npos) << e;
  e = write("a.png b.png 0 0 500 0 320 0 510 240 0 0 1 x");
  EXPECT_NE(e.find("line 3: 14 fields"), std::string::npos) << e;
  std::string bad_number = good;
  bad_number.replace(bad_number.find(" 500 "), 5, " 5OO ");
  e = write(bad_number);
  EXPECT_NE(e.find("line 3: field 5 '5OO' is not a finite number"), std::string::npos) << e;
  e = write(PairLine("a", "b", 4, 0, kK0, kK1, T));
  EXPECT_NE(e.find("line 3: rot0 is 4"), std::string::npos) << e;
  cv::Matx33d bad_K = kK1;
  bad_K(0, 0) = -1;
  e = write(PairLine("a", "b", 0, 0, kK0, bad_K, T));
  EXPECT_NE(e.find("line 3: K1 is not a camera matrix"), std::string::npos) << e;
  EXPECT_NE(ErrorOf([&] { ReadPosePairs(dir / "missing.txt"); }).find("cannot open pairs file"),
            std::string::npos);
  std::ofstream(dir / "empty.txt") << "\n# nothing\n";
  EXPECT_NE(ErrorOf([&] { ReadPosePairs(dir / "empty.txt"); }).find("has no pairs"),
            std::string::npos);
}

TEST(PoseView, ResizeScalesK) {
  const cv::Mat image = testing::NoiseImage(640, 480, 1);
  const PoseView v = PreparePoseView(image, kK0, 0, 320);
  EXPECT_EQ(v.image.cols, 320);
  EXPECT_EQ(v.image.rows, 240);
  EXPECT_NEAR(v.K(0, 0), 250, 1e-9);
  EXPECT_NEAR(v.K(1, 1), 255, 1e-9);
  EXPECT_NEAR(v.K(0, 2), 160, 1e-9);
  EXPECT_NEAR(v.K(1, 2), 120, 1e-9);
  const PoseView same = PreparePoseView(image, kK0, 0, 0);
  EXPECT_EQ(same.image.size(), image.size());
  EXPECT_EQ(same.K, kK0);
  EXPECT_THROW(PreparePoseView(cv::Mat(), kK0, 0, 0), Error);
  EXPECT_THROW(PreparePoseView(image, kK0, 4, 0), Error);
}

// A bright dot at the projection of X; after rotating, the dot must sit at
// the projection by the rotated camera.
TEST(PoseView, RotationMovesPixelsAndKTogether) {
  const cv::Vec3d X(0.7, -0.4, 5.0);
  const cv::Point2d p = Project(kK0, X);
  cv::Mat image(480, 640, CV_8UC1, cv::Scalar(0));
  image.at<unsigned char>(static_cast<int>(std::lround(p.y)), static_cast<int>(std::lround(p.x))) =
      255;
  for (int rot = 1; rot <= 3; ++rot) {
    const PoseView v = PreparePoseView(image, kK0, rot, 0);
    cv::Point max_loc;
    cv::minMaxLoc(v.image, nullptr, nullptr, nullptr, &max_loc);
    // The camera frame rotates with the image: the relative pose from the
    // original camera to the rotated one is RotateRelativePose(I, 0, rot).
    const cv::Matx44d T = RotateRelativePose(cv::Matx44d::eye(), 0, rot);
    const cv::Point2d q = Project(v.K, Transform(T, X));
    EXPECT_NEAR(q.x, max_loc.x, 0.6) << "rot " << rot;
    EXPECT_NEAR(q.y, max_loc.y, 0.6) << "rot " << rot;
    EXPECT_EQ(v.image.cols, rot % 2 ? 480 : 640);
  }
}

TEST(PosePair, ExactMatchesGiveZeroErrorAndFullPrecision) {
  const cv::Matx44d T = MakeT({0.05, -0.15, 0.02}, {-1.0, 0.1, 0.3});
  const Matches m = SceneMatches(kK0, kK1, T, 200);
  const PosePairResult r = EvaluatePosePair("a b", m, kK0, kK1, T);
  ASSERT_TRUE(r.pose_found);
  EXPECT_LT(r.pose_error(), 0.05);
  EXPECT_DOUBLE_EQ(r.precision, 1.0);
  EXPECT_EQ(r.num_matches, 200);

  // Rotated views: matches in rotated pixels, rotated K and T: same errors.
  for (int rot0 = 0; rot0 < 4; ++rot0) {
    const int rot1 = (rot0 + 1) % 4;
    const PoseView v0 = PreparePoseView(cv::Mat(480, 640, CV_8UC1), kK0, rot0, 0);
    const PoseView v1 = PreparePoseView(cv::Mat(500, 600, CV_8UC1), kK1, rot1, 0);
    const cv::Matx44d Tr = RotateRelativePose(T, rot0, rot1);
    const Matches mr = SceneMatches(v0.K, v1.K, Tr, 200);
    const PosePairResult rr = EvaluatePosePair("a b", mr, v0.K, v1.K, Tr);
    ASSERT_TRUE(rr.pose_found);
    EXPECT_LT(rr.pose_error(), 0.05);
    // And the rotated ground truth is the original one seen from rotated cameras.
    const cv::Matx44d back = RotateRelativePose(cv::Matx44d::eye(), 0, rot1).inv() * Tr *
                             RotateRelativePose(cv::Matx44d::eye(), 0, rot0);
    EXPECT_LT(cv::norm(back - T), 1e-9);
  }
}

TEST(PosePair, PrecisionThresholdAndDegenerateInput) {
  const cv::Matx44d T = MakeT({0, 0.1, 0}, {1, 0, 0});
  Matches m = SceneMatches(kK0, kK1, T, 50);
  for (int i = 0; i < 50; ++i) m.points1[i].y += i < 25 ? 20.f : 0.f;  // half are wrong
  PoseEvalOptions options;
  const PosePairResult r = EvaluatePosePair("a b", m, kK0, kK1, T, options);
  EXPECT_NEAR(r.precision, 0.5, 1e-9);

  const PosePairResult none = EvaluatePosePair("a b", Matches{}, kK0, kK1, T);
  EXPECT_FALSE(none.pose_found);
  EXPECT_TRUE(std::isinf(none.pose_error()));
  EXPECT_DOUBLE_EQ(none.precision, 0.0);

  options.epipolar_threshold = 0;
  EXPECT_THROW(EvaluatePosePair("a b", m, kK0, kK1, T, options), Error);
}

TEST(PoseSummary, AucPrecisionAndFailures) {
  std::vector<PosePairResult> results(4);
  const double errors[] = {1, 2, 3, 4};
  for (int i = 0; i < 4; ++i) {
    results[i].rotation_error = errors[i];
    results[i].translation_error = errors[i] / 2;
    results[i].precision = 0.5;
    results[i].num_matches = 100;
    results[i].seconds = 0.5;
  }
  PoseSummary s = SummarizePose(results);
  EXPECT_NEAR(s.auc[0], 60.0, 1e-9);  // see PoseAuc's test
  EXPECT_NEAR(s.precision, 50.0, 1e-9);
  EXPECT_DOUBLE_EQ(s.matches, 100.0);
  results.push_back(FailedPosePair("x y", "cannot read"));
  s = SummarizePose(results);
  EXPECT_EQ(s.pairs, 5);
  EXPECT_EQ(s.failed, 1);
  EXPECT_NEAR(s.precision, 40.0, 1e-9);
  EXPECT_DOUBLE_EQ(s.matches, 100.0);
  EXPECT_LT(s.auc[0], 60.0);
  EXPECT_EQ(SummarizePose({}).pairs, 0);
}

TEST(RunPoseEval, MissingImageFailsAndTheRunGoesOn) {
  const fs::path dir = testing::TempDir("pose_run");
  testing::WritePng((dir / "a.png").string(), testing::NoiseImage(640, 480, 1));
  testing::WritePng((dir / "b.png").string(), testing::NoiseImage(600, 500, 2));
  const cv::Matx44d T = MakeT({0.05, -0.15, 0.02}, {-1.0, 0.1, 0.3});
  {
    std::ofstream out(dir / "pairs.txt");
    out << PairLine("a.png", "missing.png", 0, 0, kK0, kK1, T) << "\n"
        << PairLine("a.png", "b.png", 0, 0, kK0, kK1, T) << "\n";
  }
  const auto pairs = ReadPosePairs(dir / "pairs.txt");
  testing::FakeMatcher matcher([&](const cv::Mat& a, const cv::Mat& b) {
    // The matcher sees the resized images; matches in their pixels.
    EXPECT_EQ(a.cols, 320);
    EXPECT_EQ(b.cols, 320);
    EXPECT_EQ(b.rows, 267);  // round(500 * 320 / 600)
    const PoseView v0 = PreparePoseView(cv::Mat(480, 640, CV_8UC1), kK0, 0, 320);
    const PoseView v1 = PreparePoseView(cv::Mat(500, 600, CV_8UC1), kK1, 0, 320);
    return SceneMatches(v0.K, v1.K, T, 100);
  });
  RunOptions run;
  run.label = "fake";
  const auto results = RunPoseEval(matcher, pairs, dir, 320, PoseEvalOptions{}, run);
  ASSERT_EQ(results.size(), 2u);
  EXPECT_TRUE(results[0].failed);
  EXPECT_NE(results[0].error.find("missing.png does not exist"), std::string::npos)
      << results[0].error;
  EXPECT_FALSE(results[1].failed);
  EXPECT_LT(results[1].pose_error(), 0.1);
  EXPECT_EQ(SummarizePose(results).failed, 1);
}

TEST(PoseBenchmarkTest, ResultRecordsKeepTheRotationSearchsTurn) {
  // The turn reaches the per-pair records (rcm eval --results) of both
  // benchmarks and reads back; a record without one (upright, or written
  // before the field) reads as 0.
  Matches m;
  m.points0 = {{1, 2}};
  m.points1 = {{3, 4}};
  m.confidence = {0.5f};
  m.quarter_turns = 3;
  const cv::Matx33d K(100, 0, 50, 0, 100, 50, 0, 0, 1);
  const PosePairResult pose = EvaluatePosePair("a b", m, K, K, cv::Matx44d::eye(), {});
  EXPECT_EQ(pose.quarter_turns, 3);
  nlohmann::json j = ToJson(pose);
  EXPECT_EQ(j["quarter_turns"], 3);
  EXPECT_EQ(PosePairResultFromJson(j).quarter_turns, 3);
  j.erase("quarter_turns");
  EXPECT_EQ(PosePairResultFromJson(j).quarter_turns, 0);
  HomographyPairResult h;
  h.name = "s/1-2";
  h.sequence = "s";
  h.quarter_turns = 2;
  nlohmann::json hj = ToJson(h);
  EXPECT_EQ(HomographyPairResultFromJson(hj).quarter_turns, 2);
  h.quarter_turns = 0;
  EXPECT_FALSE(ToJson(h).contains("quarter_turns"));
}

}  // namespace
}  // namespace rcm
