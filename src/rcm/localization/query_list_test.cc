#include "rcm/localization/query_list.h"

#include <gtest/gtest.h>

#include <fstream>

#include <opencv2/calib3d.hpp>

#include "rcm/util/testing.h"

namespace rcm {
namespace {

using testing::ExpectError;

class QueryListTest : public testing::TempDirTest {
 protected:
  std::string Write(const std::string& text) {
    std::ofstream(Dir("q.txt")) << text;
    return Dir("q.txt");
  }
};

TEST_F(QueryListTest, ReadsHlocLines) {
  const auto q = ReadQueryList(Write("# Aachen-style\n"
                                     "query/day/a.jpg SIMPLE_RADIAL 1600 1067 1469.2 800 533.5 -0.035\n"
                                     "\n"
                                     "b.png PINHOLE 1024 683 919.8 921.8 506.9 335.8  # a comment\n"));
  ASSERT_EQ(q.size(), 2u);
  EXPECT_EQ(q[0].name, "query/day/a.jpg");
  EXPECT_EQ(q[0].camera.model, "SIMPLE_RADIAL");
  EXPECT_EQ(q[0].camera.width, 1600);
  EXPECT_EQ(q[0].camera.height, 1067);
  EXPECT_EQ(q[0].camera.params, (std::vector<double>{1469.2, 800, 533.5, -0.035}));
  EXPECT_EQ(q[1].camera.model, "PINHOLE");
  EXPECT_EQ(q[1].camera.params.size(), 4u);
}

TEST_F(QueryListTest, WrittenListsReadBackExactly) {
  const std::vector<QueryCamera> q = {
      {"views/a.jpg", {"SIMPLE_RADIAL", 1600, 1067, {1469.2000000000001, 800.5, 533.25, -0.035}}},
      {"c.png", {"PINHOLE", 64, 48, {50, 51.5, 32, 24.125}}}};
  WriteQueryList(Dir("written.txt"), q);
  const std::vector<QueryCamera> back = ReadQueryList(Dir("written.txt"));
  ASSERT_EQ(back.size(), 2u);
  for (size_t i = 0; i < q.size(); ++i) {
    EXPECT_EQ(back[i].name, q[i].name);
    EXPECT_EQ(back[i].camera.model, q[i].camera.model);
    EXPECT_EQ(back[i].camera.width, q[i].camera.width);
    EXPECT_EQ(back[i].camera.height, q[i].camera.height);
    EXPECT_EQ(back[i].camera.params, q[i].camera.params);
  }
  // The list is split on white space: a name with a space could not be read back.
  ExpectError([&] { WriteQueryList(Dir("bad.txt"), {{"a b.jpg", q[1].camera}}); },
              "query name 'a b.jpg' has white space");
  EXPECT_FALSE(std::filesystem::exists(Dir("bad.txt")));
}

TEST_F(QueryListTest, BadLinesAreRefusedWithTheirNumber) {
  ExpectError([&] { ReadQueryList(Write("a.png PINHOLE 640 480 500 500 320\n")); },
              "line 1: PINHOLE takes 4 parameters, got 3");
  ExpectError([&] { ReadQueryList(Write("# c\na.png FISHEYE 640 480 500 320 240\n")); },
              "line 2: camera model 'FISHEYE' is not one of");
  ExpectError([&] { ReadQueryList(Write("a.png PINHOLE 640 480 -500 500 320 240\n")); },
              "line 1: focal length must be positive");
  ExpectError([&] { ReadQueryList(Write("a.png PINHOLE 640 480 500 500 900 240\n")); },
              "principal point (900, 240) is outside the 640x480 image");
  ExpectError([&] { ReadQueryList(Write("a.png PINHOLE 0 480 500 500 320 240\n")); },
              "width 0 is not a positive whole number");
  ExpectError([&] { ReadQueryList(Write("a.png PINHOLE 640 480 5x0 500 320 240\n")); },
              "parameter '5x0' is not a finite number");
  ExpectError([&] { ReadQueryList(Write("a.png PINHOLE 640\n")); }, "line 1: expected NAME MODEL");
  ExpectError([&] {
    ReadQueryList(Write("a.png PINHOLE 640 480 500 500 320 240\na.png PINHOLE 640 480 500 500 320 240\n"));
  }, "line 2: query a.png is listed twice");
  ExpectError([&] { ReadQueryList(Write("# nothing\n")); }, "lists no query");
  ExpectError([&] { ReadQueryList(Dir("none.txt")); }, "does not exist");
}

TEST(QueryCamera, PinholePointsShiftToColmapsConvention) {
  ColmapModelCamera c;
  c.model = "PINHOLE";
  c.width = 640, c.height = 480;
  c.params = {500, 510, 320, 240};
  PinholeIntrinsics k;
  const auto p = UndistortToPinhole(c, {{10.f, 20.f}}, &k);
  EXPECT_EQ(k.fx, 500);
  EXPECT_EQ(k.fy, 510);
  ASSERT_EQ(p.size(), 1u);
  EXPECT_DOUBLE_EQ(p[0].x, 10.5);
  EXPECT_DOUBLE_EQ(p[0].y, 20.5);
}

TEST(QueryCamera, RadialDistortionIsUndone) {
  // A point projected through SIMPLE_RADIAL (k = -0.05) comes back to its
  // pinhole projection.
  ColmapModelCamera c;
  c.model = "SIMPLE_RADIAL";
  c.width = 1600, c.height = 1200;
  c.params = {1400, 800, 600, -0.05};
  const std::vector<cv::Point3d> X = {{0.3, -0.2, 1.0}, {-0.4, 0.3, 1.0}};
  std::vector<cv::Point2d> distorted;
  const cv::Matx33d K(1400, 0, 800, 0, 1400, 600, 0, 0, 1);
  cv::projectPoints(X, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, cv::Vec4d(-0.05, 0, 0, 0),
                    distorted);
  std::vector<Point2f> rcm_pixels;
  for (const auto& d : distorted) {
    rcm_pixels.push_back({static_cast<float>(d.x - 0.5), static_cast<float>(d.y - 0.5)});
  }
  PinholeIntrinsics k;
  const auto p = UndistortToPinhole(c, rcm_pixels, &k);
  for (size_t i = 0; i < X.size(); ++i) {
    EXPECT_NEAR(p[i].x, 1400 * X[i].x / X[i].z + 800, 0.01);
    EXPECT_NEAR(p[i].y, 1400 * X[i].y / X[i].z + 600, 0.01);
  }
}

TEST(QueryCamera, CameraSpecs) {
  const auto c = PinholeCameraFromSpec("900", cv::Size(1024, 683));
  EXPECT_EQ(c.params, (std::vector<double>{900, 900, 512, 341.5}));
  const auto d = PinholeCameraFromSpec("900,910,500,330", cv::Size(1024, 683));
  EXPECT_EQ(d.params, (std::vector<double>{900, 910, 500, 330}));
  ExpectError([] { PinholeCameraFromSpec("0", cv::Size(10, 10)); }, "is not positive");
  ExpectError([] { PinholeCameraFromSpec("1,2,3", cv::Size(10, 10)); },
              "--camera takes f, fx,fy or fx,fy,cx,cy");
}

}  // namespace
}  // namespace rcm
