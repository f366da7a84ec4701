#include "rcm/matching/draw_matches.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <string>

#include "rcm/util/check.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

using testing::ErrorOf;

Matches OneMatch(Point2f p0, Point2f p1, float confidence) {
  Matches m;
  m.points0 = {p0};
  m.points1 = {p1};
  m.confidence = {confidence};
  return m;
}

TEST(DrawMatchesTest, ConfidenceColours) {
  EXPECT_EQ(ConfidenceColor(0.f), cv::Scalar(0, 0, 255));     // red
  EXPECT_EQ(ConfidenceColor(0.5f), cv::Scalar(0, 255, 255));  // yellow
  EXPECT_EQ(ConfidenceColor(1.f), cv::Scalar(0, 255, 0));     // green
  EXPECT_EQ(ConfidenceColor(7.f), ConfidenceColor(1.f));
  EXPECT_EQ(ConfidenceColor(std::nanf("")), ConfidenceColor(0.f));
}

TEST(DrawMatchesTest, LayoutAndPointsLandWhereTheyShould) {
  const cv::Mat image0(100, 120, CV_8UC1, cv::Scalar(0));
  const cv::Mat image1(80, 90, CV_8UC3, cv::Scalar(0, 0, 0));
  DrawMatchesOptions options;
  options.title = "test";
  options.draw_lines = false;
  const Matches m = OneMatch({30.f, 40.f}, {50.f, 60.f}, 1.f);
  const cv::Mat canvas = DrawMatches(image0, image1, m, options);
  ASSERT_EQ(canvas.type(), CV_8UC3);
  EXPECT_EQ(canvas.cols, 120 + options.gap + 90);
  const int banner = canvas.rows - 100;
  EXPECT_GT(banner, 10);
  const cv::Vec3b green(0, 255, 0);
  EXPECT_EQ(canvas.at<cv::Vec3b>(banner + 40, 30), green);
  EXPECT_EQ(canvas.at<cv::Vec3b>(banner + 60, 120 + options.gap + 50), green);
  // The shorter image is padded below, with the background.
  EXPECT_EQ(canvas.at<cv::Vec3b>(canvas.rows - 1, canvas.cols - 1), cv::Vec3b(32, 32, 32));
}

TEST(DrawMatchesTest, ShrinksWideImages) {
  const cv::Mat image(300, 2000, CV_8UC1, cv::Scalar(128));
  DrawMatchesOptions options;
  options.max_width = 1000;
  const Matches m = OneMatch({1000.f, 150.f}, {1000.f, 150.f}, 0.f);
  const cv::Mat canvas = DrawMatches(image, image, m, options);
  EXPECT_LE(canvas.cols, 1000);
  EXPECT_GE(canvas.cols, 990);
}

TEST(DrawMatchesTest, ManyMatchesAndEmptyMatches) {
  const cv::Mat image(64, 64, CV_16UC1, cv::Scalar(30000));
  Matches m;
  for (int i = 0; i < 5000; ++i) {
    m.points0.push_back({static_cast<float>(i % 64), static_cast<float>(i / 64 % 64)});
    m.points1.push_back({static_cast<float>(i % 61), static_cast<float>(i % 59)});
    m.confidence.push_back(static_cast<float>(i % 100) / 100.f);
  }
  m.points0[7] = {std::nanf(""), 1.f};  // skipped, not a crash
  EXPECT_FALSE(DrawMatches(image, image, m).empty());
  EXPECT_FALSE(DrawMatches(image, image, Matches{}).empty());
}

TEST(DrawMatchesTest, InliersGreenOthersRedWithoutLines) {
  const cv::Mat image(100, 100, CV_8UC1, cv::Scalar(0));
  Matches m;
  m.points0 = {{20.f, 20.f}, {70.f, 70.f}};
  m.points1 = {{20.f, 20.f}, {70.f, 30.f}};
  m.confidence = {0.1f, 0.9f};  // confidence no longer picks the colour
  DrawMatchesOptions options;
  options.inliers = {1, 0};
  options.inlier_model = "homography, 3 px";
  options.gray_background = false;
  options.line_opacity = 1.0;
  const cv::Mat canvas = DrawMatches(image, image, m, options);
  const int banner = canvas.rows - 100, offset1 = 100 + options.gap;
  const cv::Vec3b green(80, 220, 60), red(60, 60, 235), black(0, 0, 0);
  EXPECT_EQ(canvas.at<cv::Vec3b>(banner + 20, 20), green);
  EXPECT_EQ(canvas.at<cv::Vec3b>(banner + 20, offset1 + 20), green);
  EXPECT_EQ(canvas.at<cv::Vec3b>(banner + 70, 70), red);
  EXPECT_EQ(canvas.at<cv::Vec3b>(banner + 30, offset1 + 70), red);
  // The inlier's line crosses the gap at y = 20; no line from the other one at its midpoint.
  const cv::Vec3b line = canvas.at<cv::Vec3b>(banner + 20, 100 + options.gap / 2);
  EXPECT_TRUE(line[1] > 150 && line[1] > 2 * line[0] && line[1] > 2 * line[2]) << line;  // anti-aliased
  EXPECT_EQ(canvas.at<cv::Vec3b>(banner + 50, 100 + options.gap / 2), cv::Vec3b(32, 32, 32));
  EXPECT_EQ(canvas.at<cv::Vec3b>(banner + 60, 90), black);
  options.inliers = {1};
  EXPECT_NE(ErrorOf([&] { DrawMatches(image, image, m, options); }).find("1 inlier flags for 2"),
            std::string::npos);
}

TEST(DrawMatchesTest, BadInputThrows) {
  const cv::Mat image(10, 10, CV_8UC1, cv::Scalar(0));
  EXPECT_NE(ErrorOf([&] { DrawMatches(cv::Mat(), image, Matches{}); }).find("image 0 is empty"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { DrawMatches(image, cv::Mat(), Matches{}); }).find("image 1 is empty"),
            std::string::npos);
  Matches m = OneMatch({1.f, 1.f}, {1.f, 1.f}, 1.f);
  m.confidence.clear();
  EXPECT_NE(ErrorOf([&] { DrawMatches(image, image, m); }).find("0 confidences"),
            std::string::npos);
  DrawMatchesOptions options;
  options.line_opacity = 2.0;
  EXPECT_NE(ErrorOf([&] { DrawMatches(image, image, Matches{}, options); }).find("line_opacity"),
            std::string::npos);
}

}  // namespace
}  // namespace rcm
