// The ALIKE matcher (alike_matcher.h): graf 1→3 against its known homography,
// resizing, self-matching, grey input, the image-set matcher, mutual nearest
// neighbours, and the errors for missing or mismatched weights.
#include "rcm/matching/alike_matcher.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "rcm/io/image.h"
#include "rcm/matching/image_set_matcher.h"
#include "rcm/matching/test_util.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;
using testing::ErrorOf;
using testing::ExpectError;
using testing::InlierFraction;
using testing::SameMatches;

// Sets (or, with nullptr, unsets) an environment variable for one scope.
class ScopedEnv {
 public:
  ScopedEnv(const char* name, const char* value) : name_(name) {
    if (const char* old = std::getenv(name)) old_ = old, had_ = true;
    value ? ::setenv(name, value, 1) : ::unsetenv(name);
  }
  ~ScopedEnv() { had_ ? ::setenv(name_, old_.c_str(), 1) : ::unsetenv(name_); }

 private:
  const char* name_;
  std::string old_;
  bool had_ = false;
};

MatcherOptions Options(MatcherMethod method) {
  MatcherOptions o;
  o.method = method;
  o.weights =
      (testing::SharedDir() / "pretrained" / (MatcherMethodName(method) + ".safetensors")).string();
  return o;
}

TEST(MutualNearestNeighboursTest, KeepsOnlyMutualPairs) {
  // 0 ↔ 1 mutual; 1 → 1 too but 1's nearest is 0; 2 ↔ 0 mutual.
  const auto d0 = torch::tensor({{1.f, 0.f}, {0.8f, 0.6f}, {0.f, 1.f}});
  const auto d1 = torch::tensor({{0.1f, 0.995f}, {0.995f, 0.1f}});
  const MutualMatches m = MutualNearestNeighbours(d0, d1);
  EXPECT_EQ(m.index0, (std::vector<int64_t>{0, 2}));
  EXPECT_EQ(m.index1, (std::vector<int64_t>{1, 0}));
  ASSERT_EQ(m.similarity.size(), 2u);
  EXPECT_NEAR(m.similarity[0], 0.995f, 1e-6);
  EXPECT_NEAR(m.similarity[1], 0.995f, 1e-6);
  EXPECT_TRUE(MutualNearestNeighbours(torch::zeros({0, 2}), d1).index0.empty());
  EXPECT_TRUE(MutualNearestNeighbours(d0, torch::zeros({0, 2})).index0.empty());
  ExpectError([&] { MutualNearestNeighbours(d0, torch::zeros({2, 3})); }, "[N0, D]");
}

TEST(AlikeMatcherTest, MissingWeightsSayWhereToFindThem) {
  MatcherOptions o;
  o.method = MatcherMethod::kAlikeL;
  {
    ScopedEnv unset("RCM_SHARED_DIR", nullptr);
    ExpectError([&] { CreateMatcher(o); },
                "ALIKE weights not found; pass --weights ../shared/pretrained/alike-l.safetensors");
    o.method = MatcherMethod::kAlikeN;
    ExpectError([&] { DefaultWeightsPath(o.method); }, "alike-n.safetensors");
  }
  const fs::path empty = testing::TempDir("alike_no_weights");
  {
    ScopedEnv set("RCM_SHARED_DIR", empty.c_str());
    const std::string e = ErrorOf([&] { CreateMatcher(o); });
    EXPECT_NE(e.find("ALIKE weights not found"), std::string::npos) << e;
    EXPECT_NE(e.find((empty / "pretrained" / "alike-n.safetensors").string()), std::string::npos)
        << e;
  }
  o.weights = (empty / "absent.safetensors").string();
  ExpectError([&] { CreateMatcher(o); }, "absent.safetensors");
  fs::remove_all(empty);
}

TEST(AlikeMatcherTest, WeightsOfTheOtherVariantAreRefused) {
  RCM_REQUIRE_SHARED_DIR();
  MatcherOptions o = Options(MatcherMethod::kAlikeN);
  o.weights = Options(MatcherMethod::kAlikeL).weights;
  ExpectError([&] { CreateMatcher(o); }, "are alike-l");
  // The default path comes from RCM_SHARED_DIR.
  o.weights.clear();
  EXPECT_EQ(CreateMatcher(o)->Name(), "alike-n");
  EXPECT_EQ(DefaultWeightsPath(MatcherMethod::kAlikeL),
            (testing::SharedDir() / "pretrained" / "alike-l.safetensors").string());
}

class AlikeGrafTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (testing::SharedDir().empty() || !fs::exists(testing::SharedDir())) {
      GTEST_SKIP() << "RCM_SHARED_DIR is not set (CI sets it to ../shared); the ALIKE weights "
                      "are in its pretrained/";
    }
    const fs::path graf = testing::SharedDir() / "data" / "homography" / "graf";
    const fs::path samples = "/usr/share/doc/opencv-doc/examples/data";
    if (fs::exists(graf / "3.png") && fs::exists(graf / "H_1_3")) {
      path0_ = (graf / "1.png").string();
      path1_ = (graf / "3.png").string();
      std::ifstream in(graf / "H_1_3");
      for (int i = 0; i < 9; ++i) in >> H_.val[i];
      ASSERT_TRUE(in.good() || in.eof());
    } else if (fs::exists(samples / "graf3.png") && fs::exists(samples / "H1to3p.xml")) {
      path0_ = (samples / "graf1.png").string();
      path1_ = (samples / "graf3.png").string();
      cv::FileStorage fs((samples / "H1to3p.xml").string(), cv::FileStorage::READ);
      cv::Mat H;
      fs["H13"] >> H;
      H_ = cv::Matx33d(H);
    } else {
      GTEST_SKIP() << "graf 1 and 3 not found in " << graf << " nor " << samples;
    }
    image0_ = ReadColorImage(path0_);
    image1_ = ReadColorImage(path1_);
  }
  std::string path0_, path1_;
  cv::Mat image0_, image1_;
  cv::Matx33d H_;
};

TEST_F(AlikeGrafTest, MatchesFollowTheHomography) {
  for (MatcherMethod method : {MatcherMethod::kAlikeN, MatcherMethod::kAlikeL}) {
    const auto matcher = CreateMatcher(Options(method));
    EXPECT_EQ(matcher->Name(), MatcherMethodName(method));
    const Matches m = matcher->Match(image0_, image1_);
    const double inliers = InlierFraction(m, H_, 3.0);
    std::printf("%s graf 1->3: %zu matches, %.3f within 3 px, %zu keypoints in image 0\n",
                MatcherMethodName(method).c_str(), m.size(), inliers, m.source_keypoints.size());
    EXPECT_GT(m.size(), 200u) << MatcherMethodName(method);
    EXPECT_GT(inliers, 0.5) << MatcherMethodName(method);
    EXPECT_LE(m.source_keypoints.size(), 4096u);
    EXPECT_GE(m.source_keypoints.size(), m.size());
    EXPECT_FALSE(m.switched);
    for (float c : m.confidence) {
      EXPECT_GE(c, 0.f);
      EXPECT_LE(c, 1.f);
    }
  }
}

TEST_F(AlikeGrafTest, ResizedMatchesAreInTheGivenImagesPixels) {
  MatcherOptions o = Options(MatcherMethod::kAlikeN);
  o.resize_long_side = 480;
  const Matches m = CreateMatcher(o)->Match(image0_, image1_);
  EXPECT_GT(m.size(), 100u);
  EXPECT_GT(InlierFraction(m, H_, 3.0), 0.5);  // ~0 if points were not mapped back
}

TEST_F(AlikeGrafTest, ImageMatchedWithItselfGivesIdentity) {
  MatcherOptions o = Options(MatcherMethod::kAlikeN);
  o.max_features = 300;
  o.resize_long_side = 400;
  const auto matcher = CreateMatcher(o);
  const Matches m = matcher->Match(image0_, image0_);
  ASSERT_GT(m.size(), 200u);
  EXPECT_GT(InlierFraction(m, cv::Matx33d::eye(), 1e-3), 0.99);
  EXPECT_LE(m.source_keypoints.size(), 300u);
}

TEST_F(AlikeGrafTest, GreyImagesAreReplicatedToThreeChannels) {
  MatcherOptions o = Options(MatcherMethod::kAlikeN);
  o.resize_long_side = 400;
  const auto matcher = CreateMatcher(o);
  const cv::Mat gray0 = ToGray(image0_), gray1 = ToGray(image1_);
  cv::Mat bgr0, bgr1;
  cv::cvtColor(gray0, bgr0, cv::COLOR_GRAY2BGR);
  cv::cvtColor(gray1, bgr1, cv::COLOR_GRAY2BGR);
  const Matches g = matcher->Match(gray0, gray1);
  EXPECT_GT(g.size(), 50u);
  EXPECT_TRUE(SameMatches(g, matcher->Match(bgr0, bgr1)));
  // What the tools read for ALIKE is colour.
  EXPECT_EQ(ReadImageForMethod(path0_, MatcherMethod::kAlikeL).channels(), 3);
  EXPECT_EQ(ReadImageForMethod(path0_, MatcherMethod::kSift).channels(), 1);
}

TEST_F(AlikeGrafTest, ImageSetMatcherEqualsThePlainMatcher) {
  ImageSetMatcherOptions o;
  o.matcher = Options(MatcherMethod::kAlikeN);
  o.matcher.resize_long_side = 400;
  o.cache_images = 1;
  const auto set = CreateImageSetMatcher({path0_, path1_}, o);
  EXPECT_EQ(set->Name(), "alike-n");
  const Matches a = set->Match(0, 1);
  const Matches b = CreateMatcher(o.matcher)->Match(image0_, image1_);
  EXPECT_TRUE(SameMatches(a, b));
  EXPECT_EQ(set->Keypoints(0).size(), b.source_keypoints.size());
  EXPECT_EQ(set->Size(1), image1_.size());
  EXPECT_TRUE(SameMatches(set->Match(0, 1), b));
  EXPECT_EQ(set->stats().pairs, 2);
  ExpectError([&] { set->Match(0, 2); }, "out of range");
}

TEST_F(AlikeGrafTest, EmptyAndTinyImages) {
  const auto matcher = CreateMatcher(Options(MatcherMethod::kAlikeN));
  ExpectError([&] { matcher->Match(cv::Mat(), image1_); }, "image 0 is empty");
  const Matches m =
      matcher->Match(cv::Mat(4, 4, CV_8UC3, cv::Scalar(0, 0, 0)), image1_(cv::Rect(0, 0, 64, 64)));
  EXPECT_TRUE(m.empty());
  EXPECT_TRUE(m.source_keypoints.empty());
}

}  // namespace
}  // namespace rcm
