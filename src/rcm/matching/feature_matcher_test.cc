#include "rcm/matching/feature_matcher.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <functional>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "rcm/io/image.h"
#include "rcm/matching/test_util.h"
#include "rcm/util/check.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

const fs::path kSamples = "/usr/share/doc/opencv-doc/examples/data";

using testing::ErrorOf;
using testing::InlierFraction;
using testing::SameMatches;

MatcherOptions Options(MatcherMethod method) {
  MatcherOptions options;
  options.method = method;
  return options;
}

class GrafTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kSamples / "graf1.png") || !fs::exists(kSamples / "graf3.png") ||
        !fs::exists(kSamples / "H1to3p.xml")) {
      GTEST_SKIP() << "opencv-doc samples (graf1.png, graf3.png, H1to3p.xml) not installed in "
                   << kSamples;
    }
    image0_ = ReadGrayImage((kSamples / "graf1.png").string());
    image1_ = ReadGrayImage((kSamples / "graf3.png").string());
    cv::FileStorage fs((kSamples / "H1to3p.xml").string(), cv::FileStorage::READ);
    cv::Mat H;
    fs["H13"] >> H;
    ASSERT_EQ(H.size(), cv::Size(3, 3));
    H_ = cv::Matx33d(H);
  }
  cv::Mat image0_, image1_;
  cv::Matx33d H_;
};

TEST_F(GrafTest, SiftMatchesFollowTheHomography) {
  const Matches m = MatchFeatures(image0_, image1_, Options(MatcherMethod::kSift));
  // graf 1->3 is a strong viewpoint change: with ratio 0.8, ~57% of the 686
  // matches are within 3 px (~390), the rest are the outliers RANSAC removes.
  EXPECT_GT(m.size(), 500u);
  EXPECT_GT(InlierFraction(m, H_, 3.0), 0.5);
  EXPECT_GT(InlierFraction(m, H_, 3.0) * m.size(), 300.0);
  EXPECT_LE(m.source_keypoints.size(), 4096u);
  EXPECT_GT(m.source_keypoints.size(), m.size());
  EXPECT_FALSE(m.switched);
  for (float c : m.confidence) {
    EXPECT_GT(c, 0.2f - 1e-6f);  // 1 - d1/d2 with d1 < 0.8 d2
    EXPECT_LE(c, 1.f);
  }
}

TEST_F(GrafTest, OrbAndAkazeMatchesFollowTheHomography) {
  for (MatcherMethod method : {MatcherMethod::kOrb, MatcherMethod::kAkaze}) {
    const Matches m = MatchFeatures(image0_, image1_, Options(method));
    EXPECT_GT(m.size(), 50u) << MatcherMethodName(method);
    EXPECT_GT(InlierFraction(m, H_, 3.0), 0.6) << MatcherMethodName(method);
  }
}

TEST_F(GrafTest, ResizedMatchesAreInTheGivenImagesPixels) {
  MatcherOptions options = Options(MatcherMethod::kSift);
  options.resize_long_side = 400;
  const Matches m = MatchFeatures(image0_, image1_, options);
  EXPECT_GT(m.size(), 50u);
  EXPECT_GT(InlierFraction(m, H_, 3.0), 0.5);  // ~0.68; ~0 if points were not mapped back
}

TEST_F(GrafTest, DeterministicAcrossRunsAndThreads) {
  const MatcherOptions options = Options(MatcherMethod::kSift);
  const int threads = cv::getNumThreads();
  cv::setNumThreads(1);
  const Matches a = MatchFeatures(image0_, image1_, options);
  cv::setNumThreads(4);
  const Matches b = MatchFeatures(image0_, image1_, options);
  cv::setNumThreads(threads);
  const Matches c = MatchFeatures(image0_, image1_, options);
  EXPECT_TRUE(SameMatches(a, b));
  EXPECT_TRUE(SameMatches(a, c));
}

TEST_F(GrafTest, ColourInputMatchesGrayInput) {
  cv::Mat bgr0, bgr1;
  cv::cvtColor(image0_, bgr0, cv::COLOR_GRAY2BGR);
  cv::cvtColor(image1_, bgr1, cv::COLOR_GRAY2BGR);
  const MatcherOptions options = Options(MatcherMethod::kOrb);
  EXPECT_TRUE(
      SameMatches(MatchFeatures(bgr0, bgr1, options), MatchFeatures(image0_, image1_, options)));
}

TEST_F(GrafTest, ImageMatchedWithItselfGivesIdentity) {
  for (MatcherMethod method : {MatcherMethod::kSift, MatcherMethod::kOrb, MatcherMethod::kAkaze}) {
    const Matches m = MatchFeatures(image0_, image0_, Options(method));
    ASSERT_GT(m.size(), 100u) << MatcherMethodName(method);
    EXPECT_GT(InlierFraction(m, cv::Matx33d::eye(), 0.01), 0.99) << MatcherMethodName(method);
  }
}

TEST_F(GrafTest, MatcherInterface) {
  const auto matcher = CreateFeatureMatcher(Options(MatcherMethod::kAkaze));
  EXPECT_EQ(matcher->Name(), "akaze");
  EXPECT_TRUE(SameMatches(matcher->Match(image0_, image1_),
                          MatchFeatures(image0_, image1_, Options(MatcherMethod::kAkaze))));
}

TEST(FeatureMatcherTest, FeaturelessImagesGiveNoMatches) {
  const cv::Mat flat(200, 300, CV_8UC1, cv::Scalar(100));
  const cv::Mat tiny(1, 1, CV_8UC1, cv::Scalar(100));
  cv::Mat noise_image(5, 7, CV_8UC1);
  cv::randu(noise_image, 0, 255);
  const cv::Mat noise = noise_image;
  for (MatcherMethod method : {MatcherMethod::kSift, MatcherMethod::kOrb, MatcherMethod::kAkaze}) {
    for (const cv::Mat* image : {&flat, &tiny, &noise}) {
      Matches m;
      EXPECT_NO_THROW(m = MatchFeatures(*image, *image, Options(method)))
          << MatcherMethodName(method) << " " << image->cols << "x" << image->rows;
      EXPECT_TRUE(m.empty());
    }
  }
}

TEST(FeatureMatcherTest, BadInputThrows) {
  const cv::Mat image(50, 50, CV_8UC1, cv::Scalar(0));
  const MatcherOptions sift = Options(MatcherMethod::kSift);
  EXPECT_NE(ErrorOf([&] { MatchFeatures(cv::Mat(), image, sift); }).find("image 0 is empty"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { MatchFeatures(image, cv::Mat(), sift); }).find("image 1 is empty"),
            std::string::npos);
  EXPECT_NE(
      ErrorOf([&] { MatchFeatures(image, image, Options(MatcherMethod::kRcm)); }).find("not rcm"),
      std::string::npos);
  EXPECT_NE(
      ErrorOf([&] { CreateFeatureMatcher(Options(MatcherMethod::kRcmLite)); }).find("not rcm-lite"),
      std::string::npos);
  MatcherOptions bad = sift;
  bad.ratio = 1.5f;
  EXPECT_NE(ErrorOf([&] { MatchFeatures(image, image, bad); }).find("ratio"), std::string::npos);
  EXPECT_NE(
      ErrorOf([&] { MatchFeatures(cv::Mat(4, 4, CV_32FC1), image, sift); }).find("8-bit or 16-bit"),
      std::string::npos);
}

}  // namespace
}  // namespace rcm
