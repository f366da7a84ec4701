// The map, results and evaluation of rcm localize on small files; the whole
// pipeline runs on real photos in tools/localize_cli_tests.cmake.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include <opencv2/imgcodecs.hpp>

#include "rcm/localization/localization_evaluation.h"
#include "rcm/localization/localization_map.h"
#include "rcm/localization/localizer.h"
#include "rcm/localization/retrieval.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;
using testing::ExpectError;

TEST(RotationToQuaternion, InvertsQuaternionToRotation) {
  for (const auto& q : std::vector<std::array<double, 4>>{
           {1, 0, 0, 0}, {0.617, -0.754, -0.171, -0.145}, {0.01, 0.99, 0.1, 0}, {0.2, 0.1, 0.9, -0.3}}) {
    const Mat3 R = QuaternionToRotation(q[0], q[1], q[2], q[3]);
    const auto back = RotationToQuaternion(R);
    const double n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    for (int i = 0; i < 4; ++i) EXPECT_NEAR(back[i], q[i] / n, 1e-12);
  }
}

class LocalizationMapTest : public testing::TempDirTest {
 protected:
  // A model of two images (a.png with three keypoints, two triangulated) and
  // their photos.
  void WriteMap(bool with_points = true, bool with_b_photo = true) {
    fs::create_directories(Dir("map/sparse"));
    fs::create_directories(Dir("photos"));
    std::ofstream(Dir("map/sparse/cameras.txt")) << "1 PINHOLE 64 48 50 50 32 24\n";
    std::ofstream(Dir("map/sparse/images.txt"))
        << "1 1 0 0 0 0 0 0 1 a.png\n10.5 20.5 1 30.5 40.5 -1 50.5 5.5 2\n"
        << "2 1 0 0 0 1 0 0 1 b.png\n\n";
    std::ofstream(Dir("map/sparse/points3D.txt"))
        << (with_points ? "1 1 2 3 0 0 0 0.5 1 0\n2 4 5 6 0 0 0 0.5 1 2\n" : "# none\n");
    cv::imwrite(Dir("photos/a.png"), cv::Mat(48, 64, CV_8U, cv::Scalar(10)));
    if (with_b_photo) cv::imwrite(Dir("photos/b.png"), cv::Mat(48, 64, CV_8U, cv::Scalar(20)));
  }
};

TEST_F(LocalizationMapTest, KeepsTriangulatedKeypointsInRcmPixels) {
  WriteMap();
  const LocalizationMap m = LoadLocalizationMap(Dir("map"), Dir("photos"), 3.0);
  ASSERT_EQ(m.images.size(), 2u);
  EXPECT_EQ(m.points, 2);
  const auto& a = m.images[0];
  ASSERT_EQ(a.keypoints.size(), 2u);
  EXPECT_FLOAT_EQ(a.keypoints[0].x, 10.f);
  EXPECT_FLOAT_EQ(a.keypoints[0].y, 20.f);
  EXPECT_EQ(a.points[1], (Vec3{4, 5, 6}));
  EXPECT_EQ(NearestPoint(a, {11.f, 21.f}, 3.0), 0);
  EXPECT_EQ(NearestPoint(a, {49.f, 6.f}, 3.0), 1);
  EXPECT_EQ(NearestPoint(a, {30.f, 40.f}, 3.0), -1);  // untriangulated
  EXPECT_EQ(NearestPoint(a, {14.f, 20.f}, 3.0), -1);  // too far
  EXPECT_EQ(NearestPoint(m.images[1], {0.f, 0.f}, 3.0), -1);
  // Each image's pose and camera, for the refinement on the map's cameras.
  EXPECT_EQ(m.images[1].pose.t, (Vec3{1, 0, 0}));
  EXPECT_EQ(m.images[1].pose.R[1][1], 1);
  EXPECT_EQ(a.camera.model, "PINHOLE");
  EXPECT_EQ(a.camera.params, (std::vector<double>{50, 50, 32, 24}));
  // An rcm sfm --poses output keeps the given cameras beside its model.
  EXPECT_FALSE(m.poses_given);
  fs::create_directories(Dir("map/known_poses"));
  std::ofstream(Dir("map/known_poses/images.txt")) << "# given\n";
  EXPECT_TRUE(LoadLocalizationMap(Dir("map"), Dir("photos"), 3.0).poses_given);
  EXPECT_FALSE(LoadLocalizationMap(Dir("map/sparse"), Dir("photos"), 3.0).poses_given);
}

TEST_F(LocalizationMapTest, ImagesLeftOutAreRemovedByName) {
  WriteMap();
  LocalizationMap m = LoadLocalizationMap(Dir("map"), Dir("photos"), 3.0);
  RemoveMapImages(m, {"a.png"});
  ASSERT_EQ(m.images.size(), 1u);
  EXPECT_EQ(m.images[0].name, "b.png");
  EXPECT_EQ(m.points, 2);  // the 3-D points stay
  ExpectError([&] { RemoveMapImages(m, {"c.png"}); }, "map image c.png left out is not in the map");
  ExpectError([&] { RemoveMapImages(m, {"b.png"}); }, "leaves no image in the map");
}

TEST_F(LocalizationMapTest, BadMapsAreRefused) {
  ExpectError([&] { LoadLocalizationMap(Dir("nothing"), Dir("photos"), 3); }, "is not a folder");
  fs::create_directories(Dir("empty"));
  ExpectError([&] { LoadLocalizationMap(Dir("empty"), Dir("photos"), 3); },
              "holds no COLMAP text model");
  WriteMap(/*with_points=*/false);
  ExpectError([&] { LoadLocalizationMap(Dir("map"), Dir("photos"), 3); }, "has no 3-D points");
}

TEST_F(LocalizationMapTest, AMissingMapPhotoIsNamed) {
  WriteMap(true, /*with_b_photo=*/false);
  ExpectError([&] { LoadLocalizationMap(Dir("map"), Dir("photos"), 3); },
              "map image b.png (in");
}

TEST_F(LocalizationMapTest, LocalizeRefusesBadInputBeforeWriting) {
  WriteMap();
  LocalizeOptions o;
  o.map = Dir("map");
  o.map_images = Dir("photos");
  o.method = "sift";
  o.output = Dir("results.txt");
  o.queries = Dir("no_queries");
  ExpectError([&] { Localize(o); }, "is neither a folder of photos nor a query list");
  std::ofstream(Dir("queries.txt")) << "q.png PINHOLE 64 48 50 50 32 24\n";
  o.queries = Dir("queries.txt");
  ExpectError([&] { Localize(o); }, "needs --query-images");
  o.query_images = Dir("photos");
  std::ofstream(Dir("pairs.txt")) << "q.png a.png\nq.png c.png\n";
  o.pairs = Dir("pairs.txt");
  ExpectError([&] { Localize(o); }, "line 2: map image c.png is not in the map");
  std::ofstream(Dir("pairs.txt")) << "x.png a.png\n";
  ExpectError([&] { Localize(o); }, "line 1: query x.png is not among the queries");
  o.refine = "sub-pixel";
  ExpectError([&] { Localize(o); }, "refine must be auto, lk or none, got 'sub-pixel'");
  o.refine = "lk";
  o.refinement.window = 4;
  ExpectError([&] { Localize(o); }, "refinement window must be odd and >= 5, got 4");
  o.refine = "auto";
  o.refinement = {};
  o.pose_refinement = "bundle";
  ExpectError([&] { Localize(o); }, "pose refinement must be auto, views or none, got 'bundle'");
  o.pose_refinement = "views";
  o.view_refinement.max_error = 0;
  ExpectError([&] { Localize(o); }, "max_error must be > 0, got 0");
  o.view_refinement = {};
  o.match_long_side = -1;
  ExpectError([&] { Localize(o); }, "match_long_side must be >= 0 (0: the photos' own size), got -1");
  o.match_long_side.reset();
  o.matcher.resize_long_side = 640;
  ExpectError([&] { Localize(o); }, "set LocalizeOptions::match_long_side, not "
              "matcher.resize_long_side (got 640)");
  o.matcher.resize_long_side = 0;
  o.retry_images = 0;
  ExpectError([&] { Localize(o); }, "retry_images must be >= 1, got 0");
  o.retry_images = 3;
  std::ofstream(Dir("queries.txt")) << "q.png PINHOLE 64 48 50 50 32 240\n";
  o.pairs.clear();
  ExpectError([&] { Localize(o); }, "line 1: principal point (32, 240) is outside");
  EXPECT_FALSE(fs::exists(Dir("results.txt")));
  EXPECT_FALSE(fs::exists(Dir("results.txt.log.jsonl")));
}

TEST_F(LocalizationMapTest, AQueryThatFailsFailsAloneAndExistingResultsAreKept) {
  WriteMap();
  LocalizeOptions o;
  o.map = Dir("map");
  o.map_images = Dir("photos");
  o.method = "sift";
  o.output = Dir("results.txt");
  std::ofstream(Dir("queries.txt")) << "a.png PINHOLE 64 48 50 50 32 24\n"
                                    << "missing.png PINHOLE 64 48 50 50 32 24\n";
  o.queries = Dir("queries.txt");
  o.query_images = Dir("photos");
  const LocalizeResult r = Localize(o);  // flat grey photos: nothing to match
  ASSERT_EQ(r.queries.size(), 2u);
  EXPECT_FALSE(r.queries[0].localized);
  EXPECT_NE(r.queries[0].failure.find("too few 2D-3D correspondences"), std::string::npos)
      << r.queries[0].failure;
  EXPECT_FALSE(r.queries[1].localized);
  EXPECT_NE(r.queries[1].failure.find("missing.png"), std::string::npos) << r.queries[1].failure;
  EXPECT_TRUE(fs::exists(Dir("results.txt")));
  EXPECT_TRUE(ReadLocalizationResults(Dir("results.txt")).empty());
  // Run again: refused without --resume or --overwrite; resumed from the log.
  ExpectError([&] { Localize(o); }, "exists: pass --resume");
  o.resume = true;
  const LocalizeResult again = Localize(o);
  ASSERT_EQ(again.queries.size(), 2u);
  EXPECT_TRUE(again.queries[0].resumed);
  EXPECT_EQ(again.queries[1].failure, r.queries[1].failure);

  // A pose that fails at a matching size below the photos' is tried once
  // more at their own size (and says why the first try failed); a photo that
  // cannot be read is not.
  o.resume = false;
  o.overwrite = true;
  o.match_long_side = 32;
  const LocalizeResult retried = Localize(o);
  ASSERT_EQ(retried.queries.size(), 2u);
  EXPECT_FALSE(retried.queries[0].localized);
  EXPECT_TRUE(retried.queries[0].retried_full_size);
  EXPECT_NE(retried.queries[0].first_failure.find("too few 2D-3D correspondences"),
            std::string::npos)
      << retried.queries[0].first_failure;
  EXPECT_FALSE(retried.queries[1].retried_full_size);
  o.retry_full_size = false;
  EXPECT_FALSE(Localize(o).queries[0].retried_full_size);
  o.retry_full_size = true;
  o.match_long_side = 64;  // the photos' own size: nothing to retry
  EXPECT_FALSE(Localize(o).queries[0].retried_full_size);
}

class ResultsTest : public testing::TempDirTest {
 protected:
  std::string Write(const std::string& name, const std::string& text) {
    std::ofstream(Dir(name)) << text;
    return Dir(name);
  }
};

// Ground truth of four cameras; results for q1..q3 off by known amounts.
TEST_F(ResultsTest, RecallAndMediansAgainstGroundTruth) {
  const std::string gt = Write("gt.txt",
                               "m0.png 64 48 50 50 32 24 1 0 0 0 0 0 0\n"
                               "q1.png 64 48 50 50 32 24 1 0 0 0 1 0 0\n"
                               "q2.png 64 48 50 50 32 24 1 0 0 0 0 0 0\n"
                               "q3.png 64 48 50 50 32 24 1 0 0 0 0 0 3\n");
  // q1: 3 cm off; q2: exact position, rotated by ~3 deg about z; q3 not localised.
  const double half = 3.0 / 2 * M_PI / 180;
  std::ofstream(Dir("r.txt")) << "q1.png 1 0 0 0 1.03 0 0\n"
                              << "q2.png " << std::cos(half) << " 0 0 " << std::sin(half)
                              << " 0 0 0\n";
  std::ofstream(Dir("r.txt.log.jsonl")) << "{\"pair\": \"q1.png\"}\n{\"pair\": \"q2.png\"}\n"
                                        << "{\"pair\": \"q3.png\"}\n";
  const LocalizationEvaluation e = EvaluateLocalization(Dir("r.txt"), gt);
  EXPECT_EQ(e.queries, 3);
  EXPECT_EQ(e.localized, 2);
  EXPECT_EQ(e.failed, 1);
  ASSERT_EQ(e.recall.size(), 6u);
  EXPECT_NEAR(e.recall[0], 1.0 / 3, 1e-12);  // 0.25 m, 2 deg: q1
  EXPECT_NEAR(e.recall[1], 2.0 / 3, 1e-12);  // 0.5 m, 5 deg: q1, q2
  EXPECT_NEAR(e.recall[3], 0.0, 1e-12);      // 1 cm, 1 deg: none
  EXPECT_NEAR(e.recall[4], 1.0 / 3, 1e-12);  // 5 cm, 2 deg: q1
  EXPECT_NEAR(e.per_query[0].position_error_m, 0.03, 1e-9);
  EXPECT_NEAR(e.per_query[1].rotation_error_deg, 3.0, 1e-4);
  EXPECT_TRUE(std::isinf(e.per_query[2].position_error_m));
  // Medians over all three (the failed one infinitely wrong): the middle value.
  EXPECT_NEAR(e.position_error_median_m, 0.03, 1e-9);
  const std::string table = LocalizationTable({{"test", e}});
  EXPECT_NE(table.find("| test | 2 / 3 | 33.3 | 66.7 |"), std::string::npos) << table;
  // A query without ground truth is named.
  std::ofstream(Dir("r.txt.log.jsonl"), std::ios::app) << "{\"pair\": \"q9.png\"}\n";
  ExpectError([&] { EvaluateLocalization(Dir("r.txt"), gt); }, "query q9.png has no camera");
}

TEST_F(ResultsTest, AReconstructedMapIsAlignedFirst) {
  // The ground truth, and a map + results in a frame scaled by 2, turned
  // 90 deg about z and shifted: X_map = 2·Rz·X_gt + (1, 2, 3).
  const std::string gt = Write("gt.txt",
                               "m0.png 64 48 50 50 32 24 1 0 0 0 0 0 0\n"
                               "m1.png 64 48 50 50 32 24 1 0 0 0 1 0 0\n"
                               "m2.png 64 48 50 50 32 24 1 0 0 0 0 1 0\n"
                               "m3.png 64 48 50 50 32 24 1 0 0 0 0 0 1\n"
                               "q.png 64 48 50 50 32 24 0.9 0.1 0.2 0.3 0.5 -1 2\n");
  const auto cams = ReadKnownCameras(gt);
  const Mat3 Rz = {{{0, -1, 0}, {1, 0, 0}, {0, 0, 1}}};
  auto to_map = [&](const CameraPose& p) {
    // Centre C' = 2·Rz·C + s; rotation R' = R·Rzᵀ; t' = −R'·C'.
    const Vec3 c = p.Centre();
    Vec3 cm{};
    for (int i = 0; i < 3; ++i) cm[i] = 2 * (Rz[i][0] * c[0] + Rz[i][1] * c[1] + Rz[i][2] * c[2]);
    cm = {cm[0] + 1, cm[1] + 2, cm[2] + 3};
    CameraPose out;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) {
        out.R[i][j] = 0;
        for (int k = 0; k < 3; ++k) out.R[i][j] += p.R[i][k] * Rz[j][k];
      }
    }
    for (int i = 0; i < 3; ++i) {
      out.t[i] = -(out.R[i][0] * cm[0] + out.R[i][1] * cm[1] + out.R[i][2] * cm[2]);
    }
    return out;
  };
  fs::create_directories(Dir("map/sparse"));
  // As rcm sfm's mapper leaves its cameras without --camera: only the poses
  // align, whatever the camera model.
  std::ofstream(Dir("map/sparse/cameras.txt")) << "1 SIMPLE_RADIAL 64 48 50 32 24 0.01\n";
  std::ofstream(Dir("map/sparse/points3D.txt")) << "";
  {
    std::ofstream images(Dir("map/sparse/images.txt"));
    images.precision(17);
    for (int i = 0; i < 4; ++i) {
      const CameraPose p = to_map(cams[i].pose);
      const auto q = RotationToQuaternion(p.R);
      images << i + 1 << " " << q[0] << " " << q[1] << " " << q[2] << " " << q[3] << " " << p.t[0]
             << " " << p.t[1] << " " << p.t[2] << " 1 " << cams[i].name << "\n\n";
    }
  }
  {
    const CameraPose p = to_map(cams[4].pose);
    const auto q = RotationToQuaternion(p.R);
    std::ofstream r(Dir("r.txt"));
    r.precision(17);
    r << "q.png " << q[0] << " " << q[1] << " " << q[2] << " " << q[3] << " " << p.t[0] << " "
      << p.t[1] << " " << p.t[2] << "\n";
  }
  LocalizationEvaluationOptions o;
  o.map = Dir("map");
  const LocalizationEvaluation e = EvaluateLocalization(Dir("r.txt"), gt, o);
  EXPECT_TRUE(e.aligned);
  EXPECT_EQ(e.alignment_cameras, 4);
  ASSERT_EQ(e.queries, 1);
  EXPECT_LT(e.per_query[0].position_error_m, 1e-6);
  EXPECT_LT(e.per_query[0].rotation_error_deg, 1e-4);
  // Unaligned, the same results are far off.
  const LocalizationEvaluation raw = EvaluateLocalization(Dir("r.txt"), gt);
  EXPECT_GT(raw.per_query[0].position_error_m, 1.0);
  // A map that is no model folder is named.
  o.map = gt;
  ExpectError([&] { EvaluateLocalization(Dir("r.txt"), gt, o); }, "gt.txt");
}

TEST(Retrieval, NearestByTinyImages) {
  cv::Mat a(48, 64, CV_8U, cv::Scalar(0)), b = a.clone(), c = a.clone();
  a(cv::Rect(0, 0, 32, 48)).setTo(255);
  b(cv::Rect(0, 0, 30, 48)).setTo(250);
  c(cv::Rect(0, 0, 64, 24)).setTo(255);
  const auto da = TinyImageDescriptor(a), db = TinyImageDescriptor(b),
             dc = TinyImageDescriptor(c);
  EXPECT_EQ(RetrieveNearest(da, {dc, db}, 1), (std::vector<int>{1}));
  EXPECT_EQ(RetrieveNearest(da, {dc, db}, 0), (std::vector<int>{1, 0}));
  ExpectError([] { TinyImageDescriptor(cv::Mat()); }, "empty image");
}

}  // namespace
}  // namespace rcm
