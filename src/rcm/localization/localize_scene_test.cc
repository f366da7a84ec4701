// rcm localize end to end on a real scene with ground truth: entry-P10's
// even views make the map (reconstructed by rcm sfm, or triangulated at the
// known cameras), its odd views are the queries, SIFT matches (fast); the
// same with the shipped RCM model in scripts/localize_scene.py.
#include <gtest/gtest.h>

#include <fstream>

#include "rcm/localization/localization_evaluation.h"
#include "rcm/localization/localizer.h"
#include "rcm/sfm/colmap_runner.h"
#include "rcm/sfm/reconstruction.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

fs::path EntryP10() { return testing::SharedDir() / "data" / "sfm" / "entry-P10"; }

struct Split {
  fs::path map_images, queries, query_list;
};

// Even views to DIR/map, odd ones to DIR/queries with a query list of their
// known intrinsics.
Split AlternateSplit(const fs::path& dir) {
  Split s{dir / "map", dir / "queries", dir / "queries.txt"};
  fs::create_directories(s.map_images);
  fs::create_directories(s.queries);
  std::ofstream list(s.query_list);
  list.precision(17);
  const auto cams = ReadGroundTruthCameras(EntryP10() / "cameras.txt");
  for (size_t i = 0; i < cams.size(); ++i) {
    const auto& c = cams[i];
    const fs::path from = EntryP10() / "images" / c.name;
    fs::copy_file(from, (i % 2 == 0 ? s.map_images : s.queries) / c.name);
    if (i % 2 == 1) {
      list << c.name << " PINHOLE " << c.width << " " << c.height << " " << c.fx << " " << c.fy
           << " " << c.cx << " " << c.cy << "\n";
    }
  }
  return s;
}

class LocalizeScene : public ::testing::TestWithParam<bool> {};

TEST_P(LocalizeScene, SiftLocalisesEveryEntryP10QueryWithin25cmAnd2Degrees) {
  RCM_REQUIRE_SHARED_DIR();
  if (!ColmapRunner().Available()) GTEST_SKIP() << "colmap is not installed (apt install colmap)";
  const bool known_poses = GetParam();
  const fs::path dir = testing::TempDir(known_poses ? "loc_known" : "loc_sfm");
  const Split split = AlternateSplit(dir);
  SfmOptions sfm;
  sfm.images = split.map_images.string();
  sfm.output = (dir / "sfm").string();
  sfm.method = "sift";
  sfm.matcher.resize_long_side = 640;
  sfm.threads = 2;
  if (known_poses) {
    sfm.poses = (EntryP10() / "cameras.txt").string();
  } else {
    sfm.camera = "919.826667,921.836562,506.896667,335.767202";
  }
  const SfmResult map = RunSfm(sfm);
  ASSERT_EQ(map.registered, 5);

  LocalizeOptions o;
  o.map = sfm.output;
  o.map_images = sfm.images;
  o.queries = split.query_list.string();
  o.query_images = split.queries.string();
  o.method = "sift";
  o.matcher.resize_long_side = 640;
  o.output = (dir / "results.txt").string();
  const LocalizeResult r = Localize(o);
  ASSERT_EQ(r.queries.size(), 5u);
  EXPECT_EQ(r.localized, 5);
  for (const auto& q : r.queries) {
    EXPECT_TRUE(q.localized) << q.name << ": " << q.failure;
    EXPECT_EQ(q.retrieved.size(), 5u);
    EXPECT_GT(q.inliers, 50) << q.name;
  }
  LocalizationEvaluationOptions eo;
  if (!known_poses) eo.map = sfm.output;
  const LocalizationEvaluation e =
      EvaluateLocalization(o.output, EntryP10() / "cameras.txt", eo);
  EXPECT_EQ(e.queries, 5);
  EXPECT_EQ(e.recall[0], 1.0) << LocalizationTable({{"sift", e}});
  // A map of five views reconstructed at 640 px is itself a few cm off.
  EXPECT_LT(e.position_error_median_m, known_poses ? 0.05 : 0.25);
  fs::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(MapKinds, LocalizeScene, ::testing::Values(true, false),
                         [](const auto& info) { return info.param ? "KnownPoses" : "Reconstructed"; });

}  // namespace
}  // namespace rcm
