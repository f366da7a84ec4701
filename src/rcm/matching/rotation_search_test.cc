#include "rcm/matching/rotation_search.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "rcm/matching/matcher.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

using testing::ErrorOf;

constexpr int kWidth = 640;
constexpr int kHeight = 480;

// Image 1 upright shows image 0's scene from a camera moved sideways: a point
// at depth-dependent disparity d moves left by d (rows stay), an epipolar
// geometry that is not a homography.
Point2f UprightImage1(const Point2f& p0, int i) {
  return {p0.x - static_cast<float>(4 + (i % 7) * 5), p0.y};
}

// Its image 0 points, spread over the image (any few of them in general position).
Point2f Image0Point(int i) {
  return {static_cast<float>(40 + (i * 37) % 560), static_cast<float>(20 + (i * 53) % 440)};
}

// A matcher right only when image 1 is upright, as RCM's features are (not
// rotation invariant): it knows image 1's turn from the bright pixel that
// the upright image 1 has at its top-left corner, and matches randomly
// otherwise. It reports image 1 as its source, so the search must map the
// source keypoints back too.
class UprightOnlyMatcher : public Matcher {
 public:
  Matches Match(const cv::Mat& image0, const cv::Mat& image1) override {
    ++calls;
    const bool upright = image1.at<uchar>(0, 0) == 255;
    Matches m;
    m.switched = true;
    cv::RNG rng(calls);
    for (int i = 0; i < matches; ++i) {
      const Point2f p0 = Image0Point(i);
      Point2f p1 = UprightImage1(p0, i);
      if (!upright) {
        p1 = {static_cast<float>(rng.uniform(0.0, static_cast<double>(image1.cols))),
              static_cast<float>(rng.uniform(0.0, static_cast<double>(image1.rows)))};
      }
      m.points0.push_back(p0);
      m.points1.push_back(p1);
      m.confidence.push_back(0.5f);
    }
    m.source_keypoints = m.points1;
    (void)image0;
    return m;
  }
  std::string Name() const override { return "fake"; }
  int calls = 0;
  int matches = 120;
};

cv::Mat UprightImage() {
  cv::Mat image(kHeight, kWidth, CV_8UC1, cv::Scalar(0));
  image.at<uchar>(0, 0) = 255;
  return image;
}

// The share of m's matches whose image 1 point is where the upright point,
// turned with image 1 by `turn`, lies.
double RightShare(const Matches& m, int turn) {
  int right = 0;
  for (std::size_t i = 0; i < m.size(); ++i) {
    std::vector<Point2f> p = {UprightImage1(m.points0[i], static_cast<int>(i))};
    // Where the point lies in the image turned by `turn`: the inverse map of
    // turning back by 4 - turn.
    MapPointsFromTurned(p, (4 - turn) % 4, turn % 2 == 0 ? kWidth : kHeight,
                        turn % 2 == 0 ? kHeight : kWidth);
    right += std::abs(m.points1[i].x - p[0].x) < 1e-3 && std::abs(m.points1[i].y - p[0].y) < 1e-3;
  }
  return m.empty() ? 0.0 : static_cast<double>(right) / m.size();
}

TEST(RotationSearch, MapPointsFromTurnedInvertsTheTurnPixelForPixel) {
  cv::Mat image(5, 7, CV_8UC1);
  for (int i = 0; i < image.rows * image.cols; ++i) image.data[i] = static_cast<uchar>(i);
  for (int k = 0; k < 4; ++k) {
    const cv::Mat turned = TurnQuarterTurns(image, k);
    ASSERT_EQ(turned.cols, k % 2 == 0 ? 7 : 5) << k;
    for (int y = 0; y < turned.rows; ++y) {
      for (int x = 0; x < turned.cols; ++x) {
        std::vector<Point2f> p = {{static_cast<float>(x), static_cast<float>(y)}};
        MapPointsFromTurned(p, k, image.cols, image.rows);
        ASSERT_EQ(turned.at<uchar>(y, x),
                  image.at<uchar>(static_cast<int>(p[0].y), static_cast<int>(p[0].x)))
            << "turn " << k << " at " << x << "," << y;
      }
    }
  }
  EXPECT_NE(ErrorOf([&] { TurnQuarterTurns(image, 4); }).find("quarter turns must be 0..3, got 4"),
            std::string::npos);
}

TEST(RotationSearch, FindsTheTurnOfASidewaysPhotoAndMapsItsPointsBack) {
  for (int turn = 1; turn <= 3; ++turn) {
    // Image 1 as the user gives it: the upright view turned by `turn`.
    const cv::Mat image1 = TurnQuarterTurns(UprightImage(), turn);
    UprightOnlyMatcher matcher;
    EXPECT_EQ(RightShare(matcher.Match(UprightImage(), image1), turn), 0.0);
    matcher.calls = 0;
    RotationSearchOptions o;
    o.below_inliers = 50;
    std::vector<RotationSearchTry> tries;
    const Matches m = MatchWithRotationSearch(matcher, UprightImage(), image1, o, &tries);
    EXPECT_EQ(matcher.calls, 4);
    ASSERT_EQ(tries.size(), 4u);
    EXPECT_EQ(tries[0].quarter_turns, 0);
    EXPECT_LT(tries[0].inliers, 50);
    // Turning back by 4 - turn makes image 1 upright.
    EXPECT_EQ(tries[4 - turn].quarter_turns, 4 - turn);
    EXPECT_EQ(tries[4 - turn].inliers, 120);
    EXPECT_EQ(m.quarter_turns, 4 - turn);
    EXPECT_EQ(RightShare(m, turn), 1.0) << "turn " << turn;
    ASSERT_EQ(m.source_keypoints.size(), m.points1.size());
    EXPECT_FLOAT_EQ(m.source_keypoints[7].x, m.points1[7].x);
    EXPECT_FLOAT_EQ(m.source_keypoints[7].y, m.points1[7].y);
  }
}

TEST(RotationSearch, AnUprightPairIsMatchedOnceAndAWeakPlainPassIsKept) {
  UprightOnlyMatcher matcher;
  RotationSearchOptions o;
  o.below_inliers = 50;
  std::vector<RotationSearchTry> tries;
  const Matches m = MatchWithRotationSearch(matcher, UprightImage(), UprightImage(), o, &tries);
  EXPECT_EQ(matcher.calls, 1);  // 120 inliers >= 50: no search
  ASSERT_EQ(tries.size(), 1u);
  EXPECT_EQ(m.quarter_turns, 0);
  EXPECT_EQ(RightShare(m, 0), 1.0);
  // Twenty right matches: the search runs, and the turned tries' lucky
  // inliers (a fundamental matrix fits eight of any twenty points, and
  // some more) do not reach 1.5x the plain pass's.
  matcher.calls = 0;
  matcher.matches = 20;
  const Matches weak = MatchWithRotationSearch(matcher, UprightImage(), UprightImage(), o, &tries);
  EXPECT_EQ(matcher.calls, 4);
  EXPECT_EQ(tries[0].inliers, 20);
  EXPECT_GE(tries[1].inliers, 8);
  EXPECT_EQ(weak.quarter_turns, 0);
  EXPECT_EQ(RightShare(weak, 0), 1.0);
  // Off (0): the matcher alone, no tries counted.
  matcher.calls = 0;
  o.below_inliers = 0;
  MatchWithRotationSearch(matcher, UprightImage(), UprightImage(), o, &tries);
  EXPECT_EQ(matcher.calls, 1);
  EXPECT_TRUE(tries.empty());
}

TEST(RotationSearch, ATurnBelowTheGateDoesNotReplaceThePlainPass) {
  // Forty right matches in the turn back, well over 1.5x the plain pass's
  // lucky fit, but fewer than the 50 inliers the plain pass had to reach: a
  // turn is held to the same gate, so the plain pass stays.
  const cv::Mat image1 = TurnQuarterTurns(UprightImage(), 1);
  UprightOnlyMatcher matcher;
  matcher.matches = 40;
  RotationSearchOptions o;
  o.below_inliers = 50;
  std::vector<RotationSearchTry> tries;
  const Matches m = MatchWithRotationSearch(matcher, UprightImage(), image1, o, &tries);
  ASSERT_EQ(tries.size(), 4u);
  EXPECT_EQ(tries[3].inliers, 40);
  EXPECT_GT(tries[3].inliers, o.min_gain * tries[0].inliers);
  EXPECT_EQ(m.quarter_turns, 0);
  // With the gate at 40 the same turn passes and is kept.
  o.below_inliers = 40;
  EXPECT_EQ(MatchWithRotationSearch(matcher, UprightImage(), image1, o, &tries).quarter_turns, 3);
}

TEST(RotationSearch, BadOptionsAndEmptyImagesAreRefused) {
  RotationSearchOptions o;
  o.below_inliers = -1;
  EXPECT_NE(ErrorOf([&] { o.Check(); }).find("below_inliers (--rotation-search-below) must be >= 0"),
            std::string::npos);
  o.below_inliers = 10;
  o.quarter_turns = {1, 4};
  EXPECT_NE(ErrorOf([&] { o.Check(); }).find("quarter turns must be 1, 2 or 3, got 4"),
            std::string::npos);
  o.quarter_turns = {2};
  o.min_gain = 0.5;
  EXPECT_NE(ErrorOf([&] { o.Check(); }).find("min_gain must be >= 1, got 0.5"), std::string::npos);
  o.min_gain = 1.5;
  UprightOnlyMatcher matcher;
  EXPECT_NE(ErrorOf([&] { MatchWithRotationSearch(matcher, cv::Mat(), UprightImage(), o); })
                .find("rotation search: an image is empty"),
            std::string::npos);
  EXPECT_NE(ErrorOf([] { CreateRotationSearchMatcher(nullptr, {}); })
                .find("rotation search needs a matcher"),
            std::string::npos);
  MatcherOptions m;
  m.rotation_search_below = -3;
  EXPECT_NE(ErrorOf([&] { m.Check(); }).find("rotation_search_below (--rotation-search-below) "
                                             "must be >= 0 epipolar inliers (0: off), got -3"),
            std::string::npos);
}

}  // namespace
}  // namespace rcm
