#include "rcm/matching/overlap_zoom.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>

#include <opencv2/core.hpp>

#include "rcm/matching/multi_pass.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

using testing::ErrorOf;

constexpr int kWidth = 640;
constexpr int kHeight = 480;
constexpr double kZoom = 3.0;  // the source shows the target's top-left third, 3x larger

// The target pixel (original pixels, centres at integers) that source pixel s shows.
double TargetOf(double s) { return (s + 0.5) / kZoom - 0.5; }

// An image whose two float channels hold each pixel's own (x, y): what a
// crop and a bilinear enlargement of it show is readable from its values.
cv::Mat CoordinateImage() {
  cv::Mat m(kHeight, kWidth, CV_32FC2);
  for (int y = 0; y < kHeight; ++y) {
    for (int x = 0; x < kWidth; ++x) m.at<cv::Vec2f>(y, x) = cv::Vec2f(x, y);
  }
  return m;
}

// A matcher whose matches are right, but whose target points are whole
// pixels of the target image it is given (as RCM's target points are only as
// fine as the target's grid): the source is image `source`, its points a
// grid; each target point is the given target's pixel nearest to the truth,
// read through the coordinates the target image holds. With `fail_enlarged`
// it returns random points for an enlarged target.
class GridMatcher : public Matcher {
 public:
  explicit GridMatcher(int source, bool fail_enlarged = false)
      : source_(source), fail_enlarged_(fail_enlarged) {}
  Matches Match(const cv::Mat& image0, const cv::Mat& image1) override {
    ++calls;
    const cv::Mat& target = source_ == 0 ? image1 : image0;
    // The target's pixel x' holds original x = a x' + b (read away from the
    // border, where a bilinear enlargement clamps).
    const cv::Vec2f p10 = target.at<cv::Vec2f>(10, 10), p20 = target.at<cv::Vec2f>(20, 20);
    const double ax = (p20[0] - p10[0]) / 10, ay = (p20[1] - p10[1]) / 10;
    const double bx = p10[0] - 10 * ax, by = p10[1] - 10 * ay;
    last_target_step = ax;
    Matches m;
    m.switched = source_ == 1;
    cv::RNG rng(calls);
    for (int j = 0; j < 11; ++j) {
      for (int i = 0; i < 15; ++i) {
        const double sx = 20 + 40 * i, sy = 20 + 40 * j;
        double tx = std::round((TargetOf(sx) - bx) / ax);
        double ty = std::round((TargetOf(sy) - by) / ay);
        if (fail_enlarged_ && ax < 0.99) {
          tx = rng.uniform(0.0, static_cast<double>(target.cols));
          ty = rng.uniform(0.0, static_cast<double>(target.rows));
        }
        const Point2f s{static_cast<float>(sx), static_cast<float>(sy)};
        const Point2f t{static_cast<float>(tx), static_cast<float>(ty)};
        m.points0.push_back(source_ == 0 ? s : t);
        m.points1.push_back(source_ == 0 ? t : s);
        m.confidence.push_back(0.5f);
      }
    }
    m.source_keypoints = source_ == 0 ? m.points0 : m.points1;
    return m;
  }
  // The zoom pass keeps the first pass's source: as the real matcher, with
  // image 0 as the source whatever `source` says.
  Matches MatchWithSource0(const cv::Mat& image0, const cv::Mat& image1) override {
    ++source0_calls;
    const int first = source_;
    source_ = 0;
    Matches m = Match(image0, image1);
    source_ = first;
    return m;
  }
  std::string Name() const override { return "fake"; }
  int calls = 0;
  int source0_calls = 0;
  double last_target_step = 1.0;

 private:
  int source_;
  bool fail_enlarged_;
};

// The largest distance of a target point from the truth, original pixels.
double MaxTargetError(const Matches& m, int source) {
  double worst = 0;
  for (std::size_t i = 0; i < m.size(); ++i) {
    const Point2f& s = source == 0 ? m.points0[i] : m.points1[i];
    const Point2f& t = source == 0 ? m.points1[i] : m.points0[i];
    worst = std::max({worst, std::abs(t.x - TargetOf(s.x)), std::abs(t.y - TargetOf(s.y))});
  }
  return worst;
}

OverlapZoomOptions Gap(double gap) {
  OverlapZoomOptions o;
  o.gap = gap;
  return o;
}

const cv::Mat kCoordinates = CoordinateImage();

TEST(OverlapZoom, EnlargesTheTargetsOverlapAndMapsThePointsBack) {
  for (const int source : {1, 0}) {
    SCOPED_TRACE("source image " + std::to_string(source));
    GridMatcher matcher(source);
    const Matches first = matcher.Match(kCoordinates, kCoordinates);
    EXPECT_GT(MaxTargetError(first, source), 0.3);  // whole target pixels (thirds off)
    matcher.calls = 0;
    OverlapZoomTrace trace;
    const Matches m = MatchWithOverlapZoom(matcher, kCoordinates, kCoordinates, Gap(1.8), &trace);
    EXPECT_EQ(matcher.calls, 2);
    EXPECT_EQ(matcher.source0_calls, 1);  // the zoom pass, with the first's source
    EXPECT_NEAR(trace.gap, kZoom, 0.05);
    EXPECT_GE(trace.first_inliers, 150);
    EXPECT_TRUE(trace.zoomed);
    EXPECT_TRUE(trace.kept);
    // The crop holds the overlap (the target's top-left third) and is enlarged
    // by the gap or as far as the target's own size allows.
    EXPECT_EQ(trace.crop.x, 0);
    EXPECT_EQ(trace.crop.y, 0);
    EXPECT_GE(trace.crop.width, TargetOf(580));
    EXPECT_LE(trace.crop.width, kWidth / kZoom * 1.5);
    EXPECT_NEAR(trace.zoom,
                std::min({trace.gap, static_cast<double>(kWidth) / trace.crop.width,
                          static_cast<double>(kHeight) / trace.crop.height}),
                1e-9);
    EXPECT_GT(trace.zoom, 2.0);
    EXPECT_NEAR(matcher.last_target_step, 1.0 / trace.zoom, 0.01);
    // Back in the given target's pixels, each point is a whole pixel of the
    // enlarged crop: within half of one of those.
    ASSERT_EQ(m.size(), first.size());
    EXPECT_LT(MaxTargetError(m, source), 0.5 / trace.zoom + 0.02);
    EXPECT_EQ(m.switched, source == 1);
    EXPECT_DOUBLE_EQ(m.zoom, trace.zoom);
    ASSERT_EQ(m.source_keypoints.size(), m.size());
  }
}

TEST(OverlapZoom, KeepsTheFirstPassBelowTheGapOrWhenTheZoomFails) {
  GridMatcher matcher(1);
  OverlapZoomTrace trace;
  const Matches below = MatchWithOverlapZoom(matcher, kCoordinates, kCoordinates, Gap(3.5), &trace);
  EXPECT_EQ(matcher.calls, 1);
  EXPECT_NEAR(trace.gap, kZoom, 0.05);
  EXPECT_FALSE(trace.zoomed);
  EXPECT_GT(MaxTargetError(below, 1), 0.3);

  GridMatcher off(1);
  MatchWithOverlapZoom(off, kCoordinates, kCoordinates, Gap(0), &trace);
  EXPECT_EQ(off.calls, 1);
  EXPECT_FALSE(trace.zoomed);

  // A zoom pass whose matches disagree with one geometry is not taken.
  GridMatcher failing(1, /*fail_enlarged=*/true);
  const Matches m = MatchWithOverlapZoom(failing, kCoordinates, kCoordinates, Gap(1.8), &trace);
  EXPECT_EQ(failing.calls, 2);
  EXPECT_TRUE(trace.zoomed);
  EXPECT_FALSE(trace.kept);
  EXPECT_LT(trace.zoom_inliers, 20);
  EXPECT_LT(MaxTargetError(m, 1), 0.51);  // the first pass, whole original pixels
  EXPECT_EQ(m.zoom, 1.0);
}

TEST(OverlapZoom, ResizesFirstAndMapsBackToTheGivenImages) {
  GridMatcher matcher(1);
  OverlapZoomOptions o = Gap(1.8);
  o.resize_long_side = kWidth;  // the size they have: a no-op resize, the same answer
  OverlapZoomTrace trace;
  const Matches m = MatchWithOverlapZoom(matcher, kCoordinates, kCoordinates, o, &trace);
  EXPECT_TRUE(trace.kept);
  EXPECT_LT(MaxTargetError(m, 1), 0.5 / trace.zoom + 0.02);
}

TEST(OverlapZoom, ResizesToTheStrideAsRcmDoes) {
  double sx = 0, sy = 0;
  const cv::Mat a = ResizeLongSide(cv::Mat(750, 1000, CV_8UC1), 640, 8, &sx, &sy);
  EXPECT_EQ(a.size(), cv::Size(640, 480));
  EXPECT_DOUBLE_EQ(sx, 1000.0 / 640);
  const cv::Mat b = ResizeLongSide(cv::Mat(481, 641, CV_8UC1), 640, 16, &sx, &sy);
  EXPECT_EQ(b.size(), cv::Size(640, 480));
  const cv::Mat c = ResizeLongSide(cv::Mat(481, 641, CV_8UC1), 640, 1, &sx, &sy);
  EXPECT_EQ(c.size(), cv::Size(640, 480));
  const cv::Mat d = ResizeLongSide(cv::Mat(40, 2000, CV_8UC1), 320, 16, &sx, &sy);
  EXPECT_EQ(d.size(), cv::Size(320, 16));  // at least one stride
  const cv::Mat same(480, 640, CV_8UC1);
  EXPECT_EQ(ResizeLongSide(same, 640, 8, &sx, &sy).data, same.data);
}

// The two steps an image-set matcher uses (its first pass from its cache):
// the plan from the first pass's matches and the target's size alone, then
// the zoom pass, together what MatchWithOverlapZoom returns; a crop that does
// not lie in the target given is refused.
TEST(OverlapZoom, PlanThenRunIsTheOnePassCall) {
  GridMatcher matcher(1);
  const Matches first = matcher.Match(kCoordinates, kCoordinates);
  OverlapZoomTrace plan;
  EXPECT_FALSE(PlanOverlapZoom(first, kCoordinates.size(), Gap(3.5), &plan));
  EXPECT_NEAR(plan.gap, kZoom, 0.05);
  ASSERT_TRUE(PlanOverlapZoom(first, kCoordinates.size(), Gap(1.8), &plan));
  EXPECT_FALSE(plan.zoomed);
  EXPECT_GT(plan.zoom, 2.0);
  OverlapZoomTrace run, whole;
  const Matches m = RunOverlapZoom(matcher, kCoordinates, kCoordinates, first, Gap(1.8), plan, &run);
  const Matches expected = MatchWithOverlapZoom(matcher, kCoordinates, kCoordinates, Gap(1.8), &whole);
  EXPECT_TRUE(run.zoomed && run.kept);
  EXPECT_EQ(run.crop, whole.crop);
  ASSERT_EQ(m.size(), expected.size());
  for (size_t k = 0; k < m.size(); ++k) {
    ASSERT_EQ(m.points0[k].x, expected.points0[k].x);
    ASSERT_EQ(m.points1[k].y, expected.points1[k].y);
  }
  OverlapZoomTrace outside = plan;
  outside.crop.x = kCoordinates.cols - outside.crop.width / 2;
  EXPECT_NE(ErrorOf([&] {
              RunOverlapZoom(matcher, kCoordinates, kCoordinates, first, Gap(1.8), outside);
            }).find("does not lie in the target"),
            std::string::npos);
}

TEST(OverlapZoom, RefusesBadOptions) {
  EXPECT_NE(ErrorOf([] { Gap(0.5).Check(); }).find("gap must be 0 (off) or > 1, got 0.5"),
            std::string::npos);
  EXPECT_NE(ErrorOf([] { Gap(1.0).Check(); }).find("gap"), std::string::npos);
  OverlapZoomOptions o = Gap(2);
  o.min_inliers = 3;
  EXPECT_NE(ErrorOf([&] { o.Check(); }).find("min_inliers must be >= 8, got 3"), std::string::npos);
  o = Gap(2);
  o.margin = -1;
  EXPECT_NE(ErrorOf([&] { o.Check(); }).find("margin must be >= 0"), std::string::npos);
  GridMatcher matcher(1);
  EXPECT_NE(ErrorOf([&] { MatchWithOverlapZoom(matcher, cv::Mat(), kCoordinates, Gap(2)); })
                .find("an image is empty"),
            std::string::npos);
  EXPECT_NE(ErrorOf([] { CreateOverlapZoomMatcher(nullptr, Gap(2)); }).find("needs a matcher"),
            std::string::npos);
}

}  // namespace
}  // namespace rcm
