#include "rcm/matching/match_refinement.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "rcm/util/testing.h"

namespace rcm {
namespace {

using testing::ExpectError;

constexpr float kShiftX = 3.3f, kShiftY = -2.6f;  // image 1 is image 0 moved by this

// A textured left half (smoothed noise) and a flat right half, and the same
// photo moved by (kShiftX, kShiftY) with sub-pixel interpolation.
struct ImagePair {
  cv::Mat image0, image1;
};
ImagePair MakePair() {
  cv::Mat noise(240, 320, CV_32F);
  cv::RNG rng(7);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), 2.0);
  cv::normalize(noise, noise, 0, 255, cv::NORM_MINMAX);
  noise(cv::Rect(160, 0, 160, 240)).setTo(128);
  ImagePair p;
  noise.convertTo(p.image0, CV_8U);
  const cv::Mat move = (cv::Mat_<double>(2, 3) << 1, 0, kShiftX, 0, 1, kShiftY);
  cv::Mat moved;
  cv::warpAffine(noise, moved, move, noise.size(), cv::INTER_CUBIC, cv::BORDER_REFLECT);
  moved.convertTo(p.image1, CV_8U);
  return p;
}

TEST(MatchRefinementTest, TexturedPointsAlignToTheTrueShiftFlatOnesKeepTheirStart) {
  const ImagePair images = MakePair();
  std::vector<Point2f> points0, start1;
  for (float y = 40; y <= 200; y += 40) {
    for (float x = 40; x <= 120; x += 40) {  // textured
      points0.push_back({x, y});
      start1.push_back({x + kShiftX + 1.4f, y + kShiftY - 1.1f});  // 1.8 px off
    }
  }
  const size_t textured = points0.size();
  points0.push_back({240, 120});  // flat: nothing to align
  start1.push_back({243, 118});
  const float nan = std::numeric_limits<float>::quiet_NaN();
  points0.push_back({nan, 10});  // not finite: kept as it is
  start1.push_back({5, 5});
  const MatchRefinementResult r = RefineMatches(images.image0, images.image1, points0, start1);
  ASSERT_EQ(r.points1.size(), points0.size());
  EXPECT_EQ(r.num_refined, static_cast<int>(textured));
  for (size_t k = 0; k < textured; ++k) {
    EXPECT_TRUE(r.refined[k]);
    EXPECT_NEAR(r.points1[k].x, points0[k].x + kShiftX, 0.1) << k;
    EXPECT_NEAR(r.points1[k].y, points0[k].y + kShiftY, 0.1) << k;
  }
  for (size_t k = textured; k < points0.size(); ++k) {
    EXPECT_FALSE(r.refined[k]);
    EXPECT_EQ(r.points1[k].x, start1[k].x);
    EXPECT_EQ(r.points1[k].y, start1[k].y);
  }
}

TEST(MatchRefinementTest, AShiftBeyondTheBoundIsNotTaken) {
  const ImagePair images = MakePair();
  const std::vector<Point2f> points0 = {{80, 120}};
  const std::vector<Point2f> start1 = {{80 + kShiftX + 3, 120 + kShiftY}};  // 3 px off
  MatchRefinementOptions o;
  o.max_shift = 1.0;
  const MatchRefinementResult r = RefineMatches(images.image0, images.image1, points0, start1, o);
  EXPECT_EQ(r.num_refined, 0);
  EXPECT_EQ(r.points1[0].x, start1[0].x);
  o.max_shift = 8.0;
  EXPECT_EQ(RefineMatches(images.image0, images.image1, points0, start1, o).num_refined, 1);
}

TEST(MatchRefinementTest, NoPointsGiveNothingAndBadInputIsNamed) {
  const ImagePair images = MakePair();
  EXPECT_EQ(RefineMatches(images.image0, images.image1, {}, {}).points1.size(), 0u);
  ExpectError([&] { RefineMatches(images.image0, images.image1, {{1, 1}}, {}); },
              "1 first points but 0 second points");
  ExpectError([&] { RefineMatches(cv::Mat(), images.image1, {}, {}); }, "needs two images");
  cv::Mat colour;
  cv::cvtColor(images.image0, colour, cv::COLOR_GRAY2BGR);
  ExpectError([&] { RefineMatches(colour, images.image1, {}, {}); }, "8-bit grey");
  MatchRefinementOptions o;
  o.window = 20;
  ExpectError([&] { o.Check(); }, "window must be odd");
  o = {};
  o.max_back_error = 0;
  ExpectError([&] { o.Check(); }, "max back error");
}

}  // namespace
}  // namespace rcm
