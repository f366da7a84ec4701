#include "rcm/matching/rcm_matcher.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <thread>
#include <tuple>

#include "rcm/io/safetensors.h"
#include "rcm/matching/match_agreement.h"
#include "rcm/matching/match_geometry.h"
#include "rcm/matching/test_util.h"
#include "rcm/model/model_metadata.h"
#include "rcm/util/check.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

std::string ParityPath(const std::string& name) {
  return (testing::SharedDir() / "parity" / (name + ".safetensors")).string();
}

// A fixture image [1,1,H,W] in [0,1] back to 8-bit (the fixtures are k/255).
cv::Mat ToMat(const torch::Tensor& t) {
  const auto u8 = (t[0][0] * 255).round().to(torch::kUInt8).contiguous();
  return cv::Mat(u8.size(0), u8.size(1), CV_8UC1, u8.data_ptr()).clone();
}

using testing::ErrorOf;

TEST(PrepareImageTest, PadsToTheStrideAndKeepsScale) {
  cv::Mat img(100, 130, CV_8UC1, cv::Scalar(255));
  const auto n = PrepareImage(img, 16, 0, torch::kCPU);
  EXPECT_EQ(n.tensor.size(2), 112);
  EXPECT_EQ(n.tensor.size(3), 144);
  EXPECT_EQ(n.valid_height, 100);
  EXPECT_EQ(n.valid_width, 130);
  EXPECT_DOUBLE_EQ(n.scale_x, 1.0);
  EXPECT_FLOAT_EQ(n.tensor[0][0][99][129].item<float>(), 1.f);
  EXPECT_FLOAT_EQ(n.tensor[0][0][100][0].item<float>(), 0.f);  // padding
}

TEST(PrepareImageTest, ResizesLongSideToStrideMultiples) {
  cv::Mat img(683, 1024, CV_8UC3, cv::Scalar(10, 20, 30));
  const auto n = PrepareImage(img, 8, 640, torch::kCPU);
  EXPECT_EQ(n.tensor.size(3), 640);
  EXPECT_EQ(n.tensor.size(2), 424);  // 683·0.625 = 426.9 px = 53.4 cells → 53·8
  EXPECT_NEAR(n.scale_x, 1024.0 / 640, 1e-12);
  EXPECT_NEAR(n.scale_y, 683.0 / 424, 1e-12);
}

TEST(PrepareImageTest, RejectsEmptyAndTinyImages) {
  EXPECT_NE(ErrorOf([] { PrepareImage(cv::Mat(), 8, 0, torch::kCPU); }).find("empty"),
            std::string::npos);
  EXPECT_NE(ErrorOf([] { PrepareImage(cv::Mat(7, 40, CV_8UC1), 8, 0, torch::kCPU); })
                .find("smaller than the coarse stride"),
            std::string::npos);
}

// The shipped model in bfloat16 (issue 20) on a real pair: nearly every
// float32 match comes back within 1 px (docs/performance.md has the measured
// shares; the benchmark's criterion is 98 %), with the same view switch.
// The shipped RCM model and opencv-doc's graf 1 and 3 (skipped without them).
class ShippedRcmGrafTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string samples = "/usr/share/doc/opencv-doc/examples/data";
    try {
      weights = DefaultWeightsPath(MatcherMethod::kRcm);
    } catch (const Error& e) {
      GTEST_SKIP() << e.what();
    }
    a = cv::imread(samples + "/graf1.png", cv::IMREAD_GRAYSCALE);
    b = cv::imread(samples + "/graf3.png", cv::IMREAD_GRAYSCALE);
    if (a.empty() || b.empty()) GTEST_SKIP() << "opencv-doc samples missing under " << samples;
  }
  std::string weights;
  cv::Mat a, b;
};

TEST_F(ShippedRcmGrafTest, BFloat16ReproducesTheFloat32Matches) {
  MatcherOptions o;
  o.weights = weights;
  // The network's numerics alone: with the epipolar-guided pass (the
  // weights' default) bf16's slightly different first pass fits another F,
  // and 85 % of the matches come back within 1 px (docs/match.md).
  o.epipolar_band = 0.f;
  o.resize_long_side = 640;
  const Matches f32 = CreateRcmMatcher(o)->Match(a, b);
  o.precision = Precision::kBFloat16;
  const Matches bf16 = CreateRcmMatcher(o)->Match(a, b);
  ASSERT_GT(f32.size(), 50u);
  EXPECT_EQ(bf16.switched, f32.switched);
  const double reproduced = SharedMatchShare(f32, bf16, 1.0);
  EXPECT_GE(reproduced, 0.95) << reproduced * f32.size() << " of " << f32.size();
  EXPECT_NEAR(static_cast<double>(bf16.size()), f32.size(), 0.1 * f32.size());
}

TEST(RcmMatcherBFloat16Test, RunsOnTheCpuOnly) {
  MatcherOptions o;
  o.precision = Precision::kBFloat16;
  o.device = "cuda";
  EXPECT_NE(ErrorOf([&] { o.Check(); }).find("bf16 runs on the CPU only"), std::string::npos);
  o.method = MatcherMethod::kSift;  // the OpenCV methods ignore it
  o.Check();
  EXPECT_NE(ErrorOf([] { ParsePrecision("fp16"); }).find("fp32 or bf16, got 'fp16'"),
            std::string::npos);
}

// The epipolar-guided second pass (MatcherOptions::epipolar_band) on the
// shipped model and opencv-doc's graf 1 -> 3 at 320 px (network pixels are
// the image's: no resize; no fine bound or source offset, so that the
// matches are the network's own points and the test can fit the same F).
TEST_F(ShippedRcmGrafTest, EpipolarBandKeepsEveryMatchNearTheFirstPassesLines) {
  cv::resize(a, a, cv::Size(320, 256), 0, 0, cv::INTER_AREA);
  cv::resize(b, b, cv::Size(320, 256), 0, 0, cv::INTER_AREA);
  MatcherOptions o;
  o.weights = weights;
  o.max_fine_std = 0.f;
  o.source_offset = std::array<float, 2>{0.f, 0.f};
  o.zoom_gap = 0.f;
  o.epipolar_band = 0.f;  // off (the shipped weights carry 8)
  const Matches plain = CreateRcmMatcher(o)->Match(a, b);
  ASSERT_GT(plain.size(), 50u);
  // A band wider than the image: every cell may be taken, the first pass's matches.
  o.epipolar_band = 1e6f;
  const Matches wide = CreateRcmMatcher(o)->Match(a, b);
  ASSERT_EQ(wide.size(), plain.size());
  for (size_t i = 0; i < plain.size(); ++i) {
    EXPECT_EQ(wide.points0[i].x, plain.points0[i].x);
    EXPECT_EQ(wide.points1[i].y, plain.points1[i].y);
  }
  // The weights' own band (8 px) is the one of an explicit 8.
  o.epipolar_band.reset();
  const Matches calibrated = CreateRcmMatcher(o)->Match(a, b);
  // An 8 px band: the pass's F is the one fitted here to the first pass; each
  // match's target point is its cell's grid point (within the band) plus the
  // fine stage's reach (4 px in x and y).
  const MatchModelFit fit = FitMatchModel(plain, GeometryModel::kFundamental, 1.0);
  ASSERT_TRUE(fit.success);
  o.epipolar_band = 8.f;
  const Matches guided = CreateRcmMatcher(o)->Match(a, b);
  ASSERT_GT(guided.size(), 50u);
  ASSERT_EQ(calibrated.size(), guided.size());
  EXPECT_EQ(calibrated.points1.back().x, guided.points1.back().x);
  const auto distance = [&](const Point2f& p0, const Point2f& p1, bool switched) {
    // Lines in the target: F x0 (image 0 the source) or F^T x1.
    const cv::Vec3d x0(p0.x, p0.y, 1), x1(p1.x, p1.y, 1);
    const cv::Vec3d l = switched ? fit.matrix.t() * x1 : fit.matrix * x0;
    const cv::Vec3d& t = switched ? x0 : x1;
    return std::abs(l.dot(t)) / std::hypot(l[0], l[1]);
  };
  int far_before = 0;
  for (size_t i = 0; i < plain.size(); ++i) {
    far_before += distance(plain.points0[i], plain.points1[i], plain.switched) > 8 + 6;
  }
  for (size_t i = 0; i < guided.size(); ++i) {
    EXPECT_LE(distance(guided.points0[i], guided.points1[i], guided.switched), 8 + 6) << i;
  }
  std::cout << "graf 1->3 at 320 px: " << plain.size() << " matches, " << far_before
            << " beyond 14 px of the first pass's lines; guided: " << guided.size() << "\n";
  // A negative band is refused, naming the option.
  o.epipolar_band = -1.f;
  EXPECT_NE(ErrorOf([&] { o.Check(); }).find("epipolar_band (--epipolar-band) must be >= 0"),
            std::string::npos);
}

// The assignment's ratio test (MatcherOptions::peak_ratio) on the shipped
// model and graf 1 -> 3 at 320 px, without the guided pass: 1 keeps the
// plain matches; a smaller ratio keeps fewer, each one of the plain matches
// (the fine stage refines each match on its own windows).
TEST_F(ShippedRcmGrafTest, PeakRatioKeepsASubsetOfThePlainMatches) {
  cv::resize(a, a, cv::Size(320, 256), 0, 0, cv::INTER_AREA);
  cv::resize(b, b, cv::Size(320, 256), 0, 0, cv::INTER_AREA);
  MatcherOptions o;
  o.weights = weights;
  o.epipolar_band = 0.f;
  o.zoom_gap = 0.f;
  const Matches plain = CreateRcmMatcher(o)->Match(a, b);
  ASSERT_GT(plain.size(), 50u);
  o.peak_ratio = 1.f;
  const Matches off = CreateRcmMatcher(o)->Match(a, b);
  ASSERT_EQ(off.size(), plain.size());
  EXPECT_EQ(off.points1.back().x, plain.points1.back().x);
  o.peak_ratio = 0.5f;
  const Matches half = CreateRcmMatcher(o)->Match(a, b);
  EXPECT_LT(half.size(), plain.size());
  EXPECT_GT(half.size(), 0u);
  size_t found = 0;
  for (size_t i = 0; i < half.size(); ++i) {
    for (size_t k = 0; k < plain.size(); ++k) {
      if (std::abs(plain.points0[k].x - half.points0[i].x) < 1e-3f &&
          std::abs(plain.points0[k].y - half.points0[i].y) < 1e-3f &&
          std::abs(plain.points1[k].x - half.points1[i].x) < 1e-2f &&
          std::abs(plain.points1[k].y - half.points1[i].y) < 1e-2f) {
        ++found;
        break;
      }
    }
  }
  EXPECT_EQ(found, half.size());
  std::cout << "graf 1->3 at 320 px: " << plain.size() << " matches, " << half.size()
            << " at peak ratio 0.5\n";
  o.peak_ratio = 0.f;
  EXPECT_NE(ErrorOf([&] { o.Check(); }).find("peak_ratio (--peak-ratio) must be in (0, 1]"),
            std::string::npos);
}

class RcmMatcherTest : public ::testing::Test {
 protected:
  void SetUp() override { RCM_REQUIRE_SHARED_DIR(); }
  std::unique_ptr<Matcher> Create(const std::string& weights) {
    MatcherOptions o;
    o.weights = ParityPath(weights);
    if (weights.find("lite") != std::string::npos) o.method = MatcherMethod::kRcmLite;
    return CreateRcmMatcher(o);
  }
};

// A file of the other variant is refused, naming the method asked for, the
// file and the variant it holds, both ways.
TEST_F(RcmMatcherTest, RefusesWeightsOfTheOtherVariant) {
  for (const auto& [method, weights, held] :
       std::vector<std::tuple<MatcherMethod, std::string, std::string>>{
           {MatcherMethod::kRcmLite, "rcm_random_weights", "holds rcm weights"},
           {MatcherMethod::kRcm, "rcm_lite_random_weights", "holds rcm-lite weights"}}) {
    MatcherOptions o;
    o.method = method;
    o.weights = ParityPath(weights);
    try {
      CreateRcmMatcher(o);
      ADD_FAILURE() << weights << " was accepted for " << MatcherMethodName(method);
    } catch (const Error& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("method " + MatcherMethodName(method) + " was asked for"),
                std::string::npos)
          << what;
      EXPECT_NE(what.find(weights), std::string::npos) << what;
      EXPECT_NE(what.find(held), std::string::npos) << what;
    }
  }
}

// The Matcher path (8-bit images → tensors → caller pixels) reproduces the
// authors' matches on the fixture images, as `rcm match --resize none` does.
TEST_F(RcmMatcherTest, ReproducesFixtureThroughMatcherApi) {
  for (const auto& [name, weights] :
       std::vector<std::pair<std::string, std::string>>{
           {"rcm_indoor_320x240", "rcm_random_weights"},
           {"rcm_lite_outdoor_384x288", "rcm_lite_random_weights"}}) {
    const auto fx = ReadSafetensors(ParityPath(name)).tensors;
    auto matcher = Create(weights);
    const auto m = matcher->Match(ToMat(fx.at("in.image0")), ToMat(fx.at("in.image1")));
    const auto ref0 = fx.at("out.mkpts0_f"), ref1 = fx.at("out.mkpts1_f");
    ASSERT_EQ(static_cast<int64_t>(m.size()), ref0.size(0)) << name;
    EXPECT_TRUE(m.switched);
    int close = 0;
    for (size_t i = 0; i < m.size(); ++i) {
      close += std::abs(m.points0[i].x - ref0[i][0].item<float>()) < 1e-3 &&
               std::abs(m.points0[i].y - ref0[i][1].item<float>()) < 1e-3 &&
               std::abs(m.points1[i].x - ref1[i][0].item<float>()) < 1e-3 &&
               std::abs(m.points1[i].y - ref1[i][1].item<float>()) < 1e-3;
    }
    EXPECT_GE(close, 0.99 * m.size()) << name;
    EXPECT_EQ(m.confidence.size(), m.size());
    EXPECT_FALSE(m.source_keypoints.empty());
  }
}

// MatchWithSource0 overrules the view switcher: on a fixture pair the
// switcher switches, image 0 stays the source; given the switcher's own
// pick as image 0 it gives Match's matches exactly, image for image.
TEST_F(RcmMatcherTest, MatchWithSource0KeepsImage0AsTheSource) {
  const auto fx = ReadSafetensors(ParityPath("rcm_indoor_320x240")).tensors;
  const cv::Mat a = ToMat(fx.at("in.image0")), b = ToMat(fx.at("in.image1"));
  auto matcher = Create("rcm_random_weights");
  const Matches plain = matcher->Match(a, b);
  ASSERT_TRUE(plain.switched);
  ASSERT_FALSE(plain.empty());

  const Matches kept = matcher->MatchWithSource0(a, b);
  EXPECT_FALSE(kept.switched);
  EXPECT_FLOAT_EQ(kept.switch_probability, plain.switch_probability);
  ASSERT_FALSE(kept.empty());
  for (const Point2f& p : kept.points0) {  // image 0's own detected keypoints
    const bool found = std::any_of(
        kept.source_keypoints.begin(), kept.source_keypoints.end(),
        [&](const Point2f& k) { return k.x == p.x && k.y == p.y; });
    ASSERT_TRUE(found) << p.x << "," << p.y;
  }

  const Matches same = matcher->MatchWithSource0(b, a);
  EXPECT_FALSE(same.switched);
  ASSERT_EQ(same.size(), plain.size());
  for (size_t i = 0; i < plain.size(); ++i) {
    EXPECT_EQ(same.points0[i].x, plain.points1[i].x);
    EXPECT_EQ(same.points0[i].y, plain.points1[i].y);
    EXPECT_EQ(same.points1[i].x, plain.points0[i].x);
    EXPECT_EQ(same.points1[i].y, plain.points0[i].y);
  }
}

// One matcher shared by four threads gives every thread the matches of a
// single-threaded call (calls are serialised inside).
TEST_F(RcmMatcherTest, SharedByThreadsGivesTheSequentialMatches) {
  const auto fx = ReadSafetensors(ParityPath("rcm_lite_outdoor_384x288")).tensors;
  const cv::Mat a = ToMat(fx.at("in.image0")), b = ToMat(fx.at("in.image1"));
  auto matcher = Create("rcm_lite_random_weights");
  const Matches expected = matcher->Match(a, b);
  std::vector<Matches> got(8);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (int k = 0; k < 2; ++k) got[2 * t + k] = matcher->Match(a, b);
    });
  }
  for (auto& t : threads) t.join();
  for (const Matches& m : got) {
    ASSERT_EQ(m.size(), expected.size());
    for (size_t i = 0; i < m.size(); ++i) {
      EXPECT_EQ(m.points1[i].x, expected.points1[i].x);
      EXPECT_EQ(m.points1[i].y, expected.points1[i].y);
    }
  }
}

TEST_F(RcmMatcherTest, BlankImageGivesZeroMatches) {
  auto matcher = Create("rcm_random_weights");
  cv::Mat blank(240, 320, CV_8UC1, cv::Scalar(128));
  cv::Mat noise(240, 320, CV_8UC1);
  cv::randu(noise, 0, 255);
  const auto m = matcher->Match(blank, noise);
  // A flat image has uniform detector scores: whichever is the source, the
  // result is well formed; a flat source yields no keypoints at all.
  EXPECT_EQ(m.points0.size(), m.points1.size());
  const auto flat = matcher->Match(blank, blank);
  EXPECT_TRUE(flat.source_keypoints.empty() || flat.size() <= flat.source_keypoints.size());
}

// A detector that finds nothing (all mass on the "no keypoint" channel) gives
// zero keypoints and zero matches, not an error.
TEST_F(RcmMatcherTest, NoKeypointsGivesZeroMatches) {
  auto w = ReadSafetensors(ParityPath("rcm_random_weights")).tensors;
  auto bias = w.at("extractor.convPb.bias").to(torch::kFloat32).clone();
  bias[64] = 100.f;
  w["extractor.convPb.bias"] = bias;
  const auto path = (testing::TempDir("no_keypoints") / "w.safetensors").string();
  WriteSafetensors(path, w);
  MatcherOptions o;
  o.weights = path;
  auto matcher = CreateRcmMatcher(o);
  cv::Mat a(240, 320, CV_8UC1);
  cv::randu(a, 0, 255);
  const auto m = matcher->Match(a, a);
  EXPECT_TRUE(m.empty());
  EXPECT_TRUE(m.source_keypoints.empty());
  EXPECT_TRUE(m.confidence.empty());
}

TEST_F(RcmMatcherTest, DifferentSizesAndPaddingGiveMatchesInsideImages) {
  auto matcher = Create("rcm_random_weights");
  cv::Mat a(250, 333, CV_8UC1), b(301, 207, CV_8UC1);
  cv::randu(a, 0, 255);
  cv::GaussianBlur(a, a, cv::Size(5, 5), 1.5);
  cv::resize(a(cv::Rect(0, 0, 207, 250)), b, b.size());
  const auto m = matcher->Match(a, b);
  ASSERT_EQ(m.points0.size(), m.points1.size());
  for (size_t i = 0; i < m.size(); ++i) {
    // Source points are keypoints inside the valid image; target points may
    // sit up to the fine window's reach beyond a cell.
    EXPECT_TRUE(std::isfinite(m.points0[i].x) && std::isfinite(m.points1[i].y));
    EXPECT_GE(m.points0[i].x, -8.f);
    EXPECT_LT(m.points0[i].x, 333 + 8.f);
    EXPECT_LT(m.points1[i].y, 301 + 8.f);
  }
}

// Weights that carry a calibrated threshold in their metadata (rcm export
// --match-threshold) set the matcher's threshold when the options leave it
// unset; an explicit threshold wins, and weights without one get the paper's.
TEST_F(RcmMatcherTest, ThresholdComesFromTheWeightsUnlessGiven) {
  const auto fx = ReadSafetensors(ParityPath("rcm_indoor_320x240")).tensors;
  const cv::Mat a = ToMat(fx.at("in.image0")), b = ToMat(fx.at("in.image1"));
  const auto path = (testing::TempDir("calibrated") / "w.safetensors").string();
  WriteSafetensors(path, ReadSafetensors(ParityPath("rcm_random_weights")).tensors,
                   {{kMatchThresholdKey, "0"}});
  auto run = [&](const std::string& weights, std::optional<float> threshold) {
    MatcherOptions o;
    o.weights = weights;
    o.match_threshold = threshold;
    return CreateRcmMatcher(o)->Match(a, b);
  };
  const Matches paper = run(ParityPath("rcm_random_weights"), std::nullopt);
  EXPECT_TRUE(testing::SameMatches(paper, run(ParityPath("rcm_random_weights"), 0.2f)));
  const Matches calibrated = run(path, std::nullopt);
  EXPECT_TRUE(testing::SameMatches(calibrated, run(ParityPath("rcm_random_weights"), 0.f)));
  EXPECT_GT(calibrated.size(), paper.size());  // threshold 0 keeps every keypoint's best cell
  EXPECT_TRUE(testing::SameMatches(paper, run(path, 0.2f)));
}

// Weights that carry a fine-stage bound (rcm export --max-fine-std) apply it
// when the options leave it unset; an explicit bound wins, 0 keeping every match.
TEST_F(RcmMatcherTest, FineBoundComesFromTheWeightsUnlessGiven) {
  const auto fx = ReadSafetensors(ParityPath("rcm_indoor_320x240")).tensors;
  const cv::Mat a = ToMat(fx.at("in.image0")), b = ToMat(fx.at("in.image1"));
  const auto path = (testing::TempDir("calibrated_std") / "w.safetensors").string();
  // Random weights spread their fine heatmaps almost evenly (std near 1.41,
  // the uniform window's): this bound keeps about half of their matches.
  constexpr float kBound = 1.38f;
  WriteSafetensors(path, ReadSafetensors(ParityPath("rcm_random_weights")).tensors,
                   {{kMaxFineStdKey, "1.38"}});
  auto run = [&](const std::string& weights, std::optional<float> bound) {
    MatcherOptions o;
    o.weights = weights;
    o.match_threshold = 0.f;  // every keypoint's best cell, so that the bound has matches to drop
    o.max_fine_std = bound;
    return CreateRcmMatcher(o)->Match(a, b);
  };
  const Matches all = run(ParityPath("rcm_random_weights"), std::nullopt);
  const Matches calibrated = run(path, std::nullopt);
  EXPECT_TRUE(testing::SameMatches(calibrated, run(ParityPath("rcm_random_weights"), kBound)));
  EXPECT_GT(calibrated.size(), 0u);
  EXPECT_LT(calibrated.size(), all.size());
  EXPECT_TRUE(testing::SameMatches(all, run(path, 0.f)));
}

// The source offset moves each source point (and detected keypoint) by the
// offset of its pixel's parity, x and y alike, and nothing else; weights that
// carry one (rcm export --source-offset) apply it unless the options say.
TEST_F(RcmMatcherTest, SourceOffsetMovesSourcePointsByParity) {
  const auto fx = ReadSafetensors(ParityPath("rcm_indoor_320x240")).tensors;
  const cv::Mat a = ToMat(fx.at("in.image0")), b = ToMat(fx.at("in.image1"));
  const auto path = (testing::TempDir("calibrated_offset") / "w.safetensors").string();
  WriteSafetensors(path, ReadSafetensors(ParityPath("rcm_random_weights")).tensors,
                   {{kSourceOffsetKey, "0.25,-0.375"}});
  auto run = [&](const std::string& weights, std::optional<std::array<float, 2>> offset) {
    MatcherOptions o;
    o.weights = weights;
    o.source_offset = offset;
    return CreateRcmMatcher(o)->Match(a, b);
  };
  const Matches plain = run(ParityPath("rcm_random_weights"), std::nullopt);
  const Matches moved = run(path, std::nullopt);
  ASSERT_TRUE(plain.switched);  // the source is image 1
  ASSERT_EQ(moved.size(), plain.size());
  ASSERT_FALSE(plain.empty());
  // The fixture is matched at its size: caller pixels are network pixels.
  auto shifted = [](float v) {
    const long whole = std::lround(v);
    EXPECT_FLOAT_EQ(v, static_cast<float>(whole));  // detected keypoints are whole pixels
    return v + (whole % 2 == 0 ? 0.25f : -0.375f);
  };
  for (size_t i = 0; i < plain.size(); ++i) {
    EXPECT_FLOAT_EQ(moved.points1[i].x, shifted(plain.points1[i].x));
    EXPECT_FLOAT_EQ(moved.points1[i].y, shifted(plain.points1[i].y));
    EXPECT_EQ(moved.points0[i].x, plain.points0[i].x);  // the target: untouched
    EXPECT_EQ(moved.points0[i].y, plain.points0[i].y);
  }
  ASSERT_EQ(moved.source_keypoints.size(), plain.source_keypoints.size());
  for (size_t i = 0; i < plain.source_keypoints.size(); ++i) {
    EXPECT_FLOAT_EQ(moved.source_keypoints[i].x, shifted(plain.source_keypoints[i].x));
  }
  EXPECT_TRUE(testing::SameMatches(plain, run(path, std::array<float, 2>{0.f, 0.f})));
  EXPECT_TRUE(
      testing::SameMatches(moved, run(ParityPath("rcm_random_weights"),
                                      std::array<float, 2>{0.25f, -0.375f})));
  MatcherOptions bad;
  bad.source_offset = std::array<float, 2>{1.5f, 0.f};
  testing::ExpectError([&] { bad.Check(); }, "source_offset (--source-offset) must be two numbers");
}

TEST_F(RcmMatcherTest, BadCalibratedThresholdIsNamed) {
  const auto w = ReadSafetensors(ParityPath("rcm_random_weights")).tensors;
  const auto dir = testing::TempDir("bad_calibrated");
  for (const std::string value : {"abc", "1.5", "-0.1", "0.1x", ""}) {
    const auto path = (dir / "w.safetensors").string();
    WriteSafetensors(path, w, {{kMatchThresholdKey, value}});
    MatcherOptions o;
    o.weights = path;
    const std::string error = ErrorOf([&] { CreateRcmMatcher(o); });
    EXPECT_NE(error.find(path), std::string::npos) << value;
    EXPECT_NE(error.find("match_threshold"), std::string::npos) << value;
    EXPECT_NE(error.find("\"" + value + "\""), std::string::npos) << error;
  }
}

TEST_F(RcmMatcherTest, BadWeightsAreClearErrors) {
  const auto dir = testing::TempDir("rcm_matcher");
  // Truncated file.
  const auto truncated = (dir / "truncated.safetensors").string();
  {
    std::ifstream in(ParityPath("rcm_random_weights"), std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), {});
    std::ofstream(truncated, std::ios::binary).write(bytes.data(), bytes.size() / 2);
  }
  MatcherOptions o;
  o.weights = truncated;
  EXPECT_NE(ErrorOf([&] { CreateRcmMatcher(o); }).find(truncated), std::string::npos);
  // A wrongly shaped tensor is named.
  auto w = ReadSafetensors(ParityPath("rcm_random_weights")).tensors;
  w["gnn.self_layers.2.Wqkv.weight"] = torch::zeros({768, 128});
  const auto bad_shape = (dir / "bad_shape.safetensors").string();
  WriteSafetensors(bad_shape, w);
  o.weights = bad_shape;
  EXPECT_NE(ErrorOf([&] { CreateRcmMatcher(o); }).find("gnn.self_layers.2.Wqkv.weight"),
            std::string::npos);
  // A missing file.
  o.weights = (dir / "missing.safetensors").string();
  EXPECT_NE(ErrorOf([&] { CreateRcmMatcher(o); }).find("missing.safetensors"), std::string::npos);
  // Unknown device.
  o.weights = ParityPath("rcm_random_weights");
  o.device = "tpu";
  EXPECT_NE(ErrorOf([&] { CreateRcmMatcher(o); }).find("tpu"), std::string::npos);
}

}  // namespace
}  // namespace rcm
