#include "rcm/matching/scale_search.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "rcm/util/testing.h"

namespace rcm {
namespace {

using testing::ErrorOf;

constexpr int kWidth = 640;
constexpr int kHeight = 480;
constexpr double kZoom = 4.0;  // image 1 shows image 0's content 4x larger

// Image 1 pixel of image 0 pixel x (pixel centres at integers): x1 + 0.5 = 4 (x0 + 0.5).
double ToImage1(double x0) { return kZoom * (x0 + 0.5) - 0.5; }

// A matcher that is right only when the two images show their content at
// about the same scale (as RCM's coarse matching is), and wrong (random
// points) otherwise; it reports image 1 as the larger-scale source. It knows
// the scene from the given images' sizes: image 1 is shrunk by 640 / cols.
class ScaleSensitiveMatcher : public Matcher {
 public:
  Matches Match(const cv::Mat& image0, const cv::Mat& image1) override {
    ++calls;
    const double shrink0 = static_cast<double>(kWidth) / image0.cols;
    const double shrink1 = static_cast<double>(kWidth) / image1.cols;
    const double ratio = kZoom * shrink0 / shrink1;  // content scale, image 1 over image 0
    Matches m;
    m.switched = ratio > 1;
    cv::RNG rng(calls);
    for (int i = 0; i < 120; ++i) {
      // Points of image 0 that stay inside image 1 (its left-top quarter).
      const double x0 = 10 + (i % 12) * 12.0, y0 = 10 + (i / 12) * 10.0;
      double x1 = (ToImage1(x0) + 0.5) / shrink1 - 0.5, y1 = (ToImage1(y0) + 0.5) / shrink1 - 0.5;
      if (ratio < 0.7 || ratio > 1.4) {
        x1 = rng.uniform(0.0, static_cast<double>(image1.cols));
        y1 = rng.uniform(0.0, static_cast<double>(image1.rows));
      }
      m.points0.push_back({static_cast<float>((x0 + 0.5) / shrink0 - 0.5),
                           static_cast<float>((y0 + 0.5) / shrink0 - 0.5)});
      m.points1.push_back({static_cast<float>(x1), static_cast<float>(y1)});
      m.confidence.push_back(0.5f);
    }
    m.source_keypoints = m.switched ? m.points1 : m.points0;
    return m;
  }
  std::string Name() const override { return "fake"; }
  int calls = 0;
};

const cv::Mat kImage0(kHeight, kWidth, CV_8UC1, cv::Scalar(0));
const cv::Mat kImage1(kHeight, kWidth, CV_8UC1, cv::Scalar(0));

// Share of matches on the true zoom, in the given images' pixels.
double RightShare(const Matches& m) {
  int right = 0;
  for (std::size_t i = 0; i < m.size(); ++i) {
    right += std::abs(m.points1[i].x - ToImage1(m.points0[i].x)) < 0.01 &&
             std::abs(m.points1[i].y - ToImage1(m.points0[i].y)) < 0.01;
  }
  return m.empty() ? 0.0 : static_cast<double>(right) / m.size();
}

TEST(ScaleSearch, ShrinksTheSourceAndKeepsTheTryThatAgrees) {
  ScaleSensitiveMatcher matcher;
  EXPECT_EQ(RightShare(matcher.Match(kImage0, kImage1)), 0.0);  // one pass: all wrong
  matcher.calls = 0;
  ScaleSearchOptions o;
  o.factors = {2, 4};
  std::vector<ScaleSearchTry> tries;
  const Matches m = MatchWithScaleSearch(matcher, kImage0, kImage1, o, &tries);
  EXPECT_EQ(matcher.calls, 3);
  ASSERT_EQ(tries.size(), 3u);
  EXPECT_EQ(tries[0].factor, 1.0);
  EXPECT_EQ(tries[2].factor, 4.0);
  EXPECT_EQ(tries[2].image, 1);  // the switcher's source, image 1
  EXPECT_EQ(tries[2].inliers, 120);
  EXPECT_LT(tries[0].inliers, 60);
  // The kept matches are in the given images' pixels, on the true zoom.
  EXPECT_EQ(RightShare(m), 1.0);
  ASSERT_EQ(m.source_keypoints.size(), m.points1.size());
  // (At equal scale the fake's source is image 0.)
  EXPECT_FLOAT_EQ(m.source_keypoints[5].x, (m.switched ? m.points1 : m.points0)[5].x);
}

TEST(ScaleSearch, BelowMatchesSearchesOnlyAfterAWeakFirstPass) {
  // The fake keeps 120 matches per pass: a gate at 120 trusts the first pass
  // (one call, its wrong matches kept); at 121 the search runs as without one.
  ScaleSensitiveMatcher matcher;
  ScaleSearchOptions o;
  o.factors = {2, 4};
  o.below_matches = 120;
  std::vector<ScaleSearchTry> tries;
  const Matches kept = MatchWithScaleSearch(matcher, kImage0, kImage1, o, &tries);
  EXPECT_EQ(matcher.calls, 1);
  ASSERT_EQ(tries.size(), 1u);
  EXPECT_EQ(tries[0].matches, 120);
  EXPECT_EQ(tries[0].inliers, -1);  // not counted
  EXPECT_EQ(RightShare(kept), 0.0);
  matcher.calls = 0;
  o.below_matches = 121;
  const Matches searched = MatchWithScaleSearch(matcher, kImage0, kImage1, o, &tries);
  EXPECT_EQ(matcher.calls, 3);
  EXPECT_EQ(tries.size(), 3u);
  EXPECT_EQ(RightShare(searched), 1.0);
  o.below_matches = -1;
  EXPECT_NE(ErrorOf([&] { o.Check(); }).find("below_matches must be >= 0, got -1"),
            std::string::npos);
  o.factors.clear();
  o.below_matches = 100;
  EXPECT_NE(ErrorOf([&] { o.Check(); }).find("gates the scale search, which is off"),
            std::string::npos);
}

TEST(ScaleSearch, NoFactorsIsOnePassAndBothImagesWithoutASwitcher) {
  ScaleSensitiveMatcher matcher;
  std::vector<ScaleSearchTry> tries;
  MatchWithScaleSearch(matcher, kImage0, kImage1, ScaleSearchOptions{}, &tries);
  EXPECT_EQ(matcher.calls, 1);
  EXPECT_TRUE(tries.empty());
  ScaleSearchOptions o;
  o.factors = {4};
  o.shrink_source_only = false;
  const Matches m = MatchWithScaleSearch(matcher, kImage0, kImage1, o, &tries);
  ASSERT_EQ(tries.size(), 3u);  // as given, image 0 shrunk, image 1 shrunk
  EXPECT_EQ(tries[1].image, 0);
  EXPECT_EQ(tries[2].image, 1);
  EXPECT_EQ(RightShare(m), 1.0);
  // Through the Matcher interface.
  auto wrapped = CreateScaleSearchMatcher(std::make_unique<ScaleSensitiveMatcher>(), o);
  EXPECT_EQ(RightShare(wrapped->Match(kImage0, kImage1)), 1.0);
  EXPECT_EQ(wrapped->Name(), "fake");
}

TEST(ScaleSearch, ParsesFactorsAndRefusesBadOnes) {
  EXPECT_TRUE(ParseScaleFactors("none").empty());
  EXPECT_EQ(ParseScaleFactors("2,4"), (std::vector<double>{2, 4}));
  EXPECT_EQ(ParseScaleFactors("1.5"), (std::vector<double>{1.5}));
  for (const char* bad : {"", "1", "0.5", "2,", "x", "2,,4", "nan"}) {
    EXPECT_NE(ErrorOf([&] { ParseScaleFactors(bad); }).find("--scale-search takes"),
              std::string::npos)
        << bad;
  }
  ScaleSearchOptions o;
  o.factors = {0.5};
  EXPECT_NE(ErrorOf([&] { o.Check(); }).find("factors must be > 1"), std::string::npos);
  o.factors = {2};
  o.inlier_threshold = 0;
  EXPECT_NE(ErrorOf([&] { o.Check(); }).find("inlier threshold"), std::string::npos);
  EXPECT_NE(ErrorOf([] { CreateScaleSearchMatcher(nullptr, {}); }).find("needs a matcher"),
            std::string::npos);
  // MatcherOptions take the search's check: a bad factor fails before any model loads.
  MatcherOptions m;
  m.method = MatcherMethod::kOrb;
  m.scale_search = {2, 1};
  EXPECT_NE(ErrorOf([&] { CreateMatcher(m); }).find("factors must be > 1, got 1"),
            std::string::npos);
  // A gate without a search is refused, not ignored.
  m.scale_search.clear();
  m.scale_search_below = 100;
  EXPECT_NE(ErrorOf([&] { CreateMatcher(m); }).find("gates the scale search, which is off"),
            std::string::npos);
}

}  // namespace
}  // namespace rcm
