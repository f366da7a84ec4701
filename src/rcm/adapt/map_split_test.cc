// rcm adapt's split of a map on hand-made COLMAP models: which images are
// held aside, which pairs judge, and their geometry against the cameras.
#include "rcm/adapt/map_split.h"

#include <gtest/gtest.h>

#include <cmath>

#include "rcm/util/testing.h"

namespace rcm {
namespace {

using testing::ExpectError;

// A camera at `centre` looking along +z (R = I), so t = -centre.
CameraPose At(double x, double y, double z) {
  CameraPose p;
  p.R = {{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
  p.t = {-x, -y, -z};
  return p;
}

// `n` images img_00.png ... in a row along x; image i observes points
// 10 i ... 10 i + 29 (30 points), so neighbours share 20, the next but one 10,
// and the rest none.
ColmapModel Row(int n, const std::string& camera_model = "PINHOLE",
                std::vector<double> params = {500, 510, 320.5, 240.5}) {
  ColmapModel m;
  m.cameras[1] = {camera_model, 640, 480, params};
  m.camera_params[1] = params;
  for (int i = n - 1; i >= 0; --i) {  // out of name order on purpose
    ColmapImage im;
    im.id = i + 1;
    im.camera_id = 1;
    char name[32];
    std::snprintf(name, sizeof(name), "img_%02d.png", i);
    im.name = name;
    im.pose = At(0.5 * i, 0, 0);
    for (int k = 0; k < 30; ++k) im.points2d.push_back({1.0 * k, 2.0 * k, 10 * i + k});
    im.points2d.push_back({5, 5, -1});  // a keypoint without a point
    im.points2d.push_back({6, 6, 10 * i});  // a point seen twice counts once
    im.observations = 31;
    m.images.push_back(im);
  }
  return m;
}

TEST(SplitMap, HoldsAsideAQuarterSpreadOverTheNames) {
  const MapSplit s = SplitMap(Row(12));
  ASSERT_EQ(s.held.size(), 3u);
  // The middles of three runs of four: (k + 0.5) * 4 = 2, 6, 10.
  EXPECT_EQ(s.held, (std::vector<std::string>{"img_02.png", "img_06.png", "img_10.png"}));
  ASSERT_EQ(s.supervising.size(), 9u);
  EXPECT_EQ(s.supervising.front(), "img_00.png");
  EXPECT_TRUE(std::is_sorted(s.supervising.begin(), s.supervising.end()));
  // Small maps still hold two aside.
  EXPECT_EQ(SplitMap(Row(4)).held.size(), 2u);
}

TEST(SplitMap, JudgingPairsHaveAHeldImageEnoughSharedPointsAndTheCamerasGeometry) {
  const MapSplit s = SplitMap(Row(12));
  // Held 2, 6, 10: each shares 20 points with its neighbours and 10 with the
  // next but one; at 15 only the neighbours: (1,2) (2,3) (5,6) (6,7) (9,10) (10,11).
  ASSERT_EQ(s.judging.size(), 6u);
  EXPECT_EQ(s.judging[0].Name(), "img_01.png img_02.png");
  EXPECT_EQ(s.judging[5].Name(), "img_10.png img_11.png");
  // Camera 1 at x = 0.5, camera 2 at x = 1: X1 = X0 - (0.5, 0, 0).
  const cv::Matx44d& T = s.judging[0].T_0to1;
  EXPECT_NEAR(T(0, 3), -0.5, 1e-12);
  EXPECT_NEAR(T(1, 3), 0, 1e-12);
  EXPECT_NEAR(T(0, 0), 1, 1e-12);
  EXPECT_EQ(T(3, 3), 1);
  // K in rcm's pixels: COLMAP's principal point less half a pixel.
  EXPECT_DOUBLE_EQ(s.judging[0].K0(0, 0), 500);
  EXPECT_DOUBLE_EQ(s.judging[0].K0(1, 1), 510);
  EXPECT_DOUBLE_EQ(s.judging[0].K0(0, 2), 320);
  EXPECT_DOUBLE_EQ(s.judging[0].K1(1, 2), 240);
  // The supervising neighbours: (0,1) (3,4) (4,5) (7,8) (8,9).
  EXPECT_EQ(s.covisible.size(), 5u);
  EXPECT_EQ(s.covisible[0], std::make_pair(std::string("img_00.png"), std::string("img_01.png")));

  MapSplitOptions loose;
  loose.min_shared_points = 10;  // next-but-ones too: (0,2) (2,4) (4,6) (6,8) (8,10)
  EXPECT_EQ(SplitMap(Row(12), loose).judging.size(), 11u);
}

TEST(SplitMap, CapsTheJudgingPairsWithAnEqualQuotaPerHeldImage) {
  MapSplitOptions capped;
  capped.max_judging_pairs = 3;  // one per held image, the middle rank of its two
  const MapSplit s = SplitMap(Row(12), capped);
  ASSERT_EQ(s.judging.size(), 3u);
  EXPECT_EQ(s.judging[0].Name(), "img_02.png img_03.png");
  EXPECT_EQ(s.judging[1].Name(), "img_06.png img_07.png");
  EXPECT_EQ(s.judging[2].Name(), "img_10.png img_11.png");
  capped.max_judging_pairs = 0;  // all
  capped.min_shared_points = 10;
  EXPECT_EQ(SplitMap(Row(12), capped).judging.size(), 11u);
}

TEST(SplitMap, RefusesSmallMapsAndDistortedCameras) {
  ExpectError([] { SplitMap(Row(3)); }, "a map of 3 images is too small to adapt to");
  ExpectError([] { SplitMap(Row(6, "SIMPLE_RADIAL", {500, 320, 240, 0.3})); }, "distortion");
  // A small distortion is ignored, as rcm pack --colmap-model does.
  const MapSplit radial = SplitMap(Row(6, "SIMPLE_RADIAL", {500, 320, 240, 0.01}));
  EXPECT_EQ(radial.judging.size(), 4u);  // held 1 and 4: (0,1) (1,2) (3,4) (4,5)
  EXPECT_DOUBLE_EQ(radial.judging[0].K0(1, 1), 500);
  MapSplitOptions bad;
  bad.held_share = 1;
  ExpectError([&] { SplitMap(Row(6), bad); }, "held_share must be in (0, 1)");
}

TEST(MapCameraSpacing, IsTheMedianDistanceToTheNearestCamera) {
  // A row 0.5 apart: every camera's nearest is 0.5 away.
  EXPECT_DOUBLE_EQ(MapCameraSpacing(Row(6)), 0.5);
  // One camera far off does not move the median.
  ColmapModel m = Row(5);
  m.images[0].pose = At(100, 0, 0);
  EXPECT_DOUBLE_EQ(MapCameraSpacing(m), 0.5);
  ExpectError([] { MapCameraSpacing(Row(1)); }, "a map of 1 images has no camera spacing");
  ColmapModel same = Row(3);
  for (ColmapImage& im : same.images) im.pose = At(1, 2, 3);
  ExpectError([&] { MapCameraSpacing(same); }, "most of its camera centres coincide");
}

}  // namespace
}  // namespace rcm
