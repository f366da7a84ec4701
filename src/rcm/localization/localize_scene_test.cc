// rcm localize end to end on a real scene with ground truth: entry-P10's
// even views make the map (reconstructed by rcm sfm, or triangulated at the
// known cameras), its odd views are the queries; SIFT (fast) on both map
// kinds at 640 px, the shipped RCM model on known poses, its map at full
// size and its queries through rcm localize's defaults (640 px, the three
// nearest map images, a failed pose retried at full size: view 9 is). The
// leave-one-out table of docs/localization.md is scripts/localize_scene.py.
#include <gtest/gtest.h>

#include <fstream>
#include <iostream>
#include <ostream>
#include <string>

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

struct SceneRun {
  std::string method;
  bool known_poses;
};
void PrintTo(const SceneRun& r, std::ostream* os) {
  *os << r.method << (r.known_poses ? ", known poses" : ", reconstructed");
}

class LocalizeScene : public ::testing::TestWithParam<SceneRun> {};

TEST_P(LocalizeScene, LocalisesEveryEntryP10QueryWithin25cmAnd2Degrees) {
  RCM_REQUIRE_SHARED_DIR();
  if (!ColmapRunner().Available()) GTEST_SKIP() << "colmap is not installed (apt install colmap)";
  const std::string method = GetParam().method;
  const bool known_poses = GetParam().known_poses;
  const bool rcm = method != "sift";
  const fs::path dir =
      testing::TempDir("loc_" + method + (known_poses ? "_known" : "_sfm"));
  const Split split = AlternateSplit(dir);
  SfmOptions sfm;
  sfm.images = split.map_images.string();
  sfm.output = (dir / "sfm").string();
  sfm.method = method;
  sfm.matcher.resize_long_side = rcm ? 0 : 640;  // RCM: full size, the tools' default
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
  // An rcm sfm output is a map as it is: the image folder comes from its record.
  o.map_images = known_poses ? sfm.images : "";
  o.queries = split.query_list.string();
  o.query_images = split.queries.string();
  o.method = method;
  if (!rcm) o.match_long_side = sfm.matcher.resize_long_side;  // RCM: the default
  o.output = (dir / "results.txt").string();
  const LocalizeResult r = Localize(o);
  ASSERT_EQ(r.queries.size(), 5u);
  EXPECT_EQ(r.localized, 5);
  for (const auto& q : r.queries) {
    EXPECT_TRUE(q.localized) << q.name << ": " << q.failure;
    EXPECT_EQ(q.retrieved.size(), 3u);  // the retrieval's default (and the retry's)
    if (q.retried_full_size) std::cout << q.name << ": retried at full size\n";
    // More than PnP's minimum (12, AbsolutePoseOptions::min_inliers). RCM's
    // far view (entry-P10_0009) has the fewest: 16 with the fifth shipped
    // model, just above 20 with the fourth; SIFT's fewest are above 50.
    EXPECT_GT(q.inliers, rcm ? 12 : 50) << q.name;
    // The stages are timed, and are shares of the query's time.
    EXPECT_GT(q.stages.pose, 0.0) << q.name;
    EXPECT_GT(q.stages.matching, 0.0) << q.name;
    EXPECT_LE(q.stages.Total(), q.seconds) << q.name;
    // pose refinement auto: on the map's cameras where they were given.
    if (known_poses) {
      EXPECT_GT(q.refinement_views, 1) << q.name;
    } else {
      EXPECT_EQ(q.refinement_views, 0) << q.name;
    }
    // refine auto: RCM's query points aligned to the map keypoints, SIFT's kept.
    if (rcm) {
      EXPECT_GT(q.refined, 0) << q.name;
    } else {
      EXPECT_EQ(q.refined, 0) << q.name;
    }
  }
  LocalizationEvaluationOptions eo;
  if (!known_poses) eo.map = sfm.output;
  const LocalizationEvaluation e =
      EvaluateLocalization(o.output, EntryP10() / "cameras.txt", eo);
  EXPECT_EQ(e.queries, 5);
  std::cout << LocalizationTable({{method, e}});  // the figures docs/localization.md quotes
  EXPECT_EQ(e.recall[0], 1.0);
  // A map of five views reconstructed at 640 px is itself a few cm off.
  EXPECT_LT(e.position_error_median_m, known_poses ? (rcm ? 0.10 : 0.05) : 0.25);
  if (rcm) {
    fs::remove_all(dir);
    return;
  }

  // The query points aligned to the map keypoints (RCM's default, asked for
  // here): most are moved, and every query is still within (0.25 m, 2 deg).
  o.refine = "lk";
  o.output = (dir / "results_lk.txt").string();
  const LocalizeResult refined = Localize(o);
  EXPECT_EQ(refined.localized, 5);
  for (const auto& q : refined.queries) {
    EXPECT_GT(q.refined, q.correspondences / 4) << q.name;
  }
  const LocalizationEvaluation el =
      EvaluateLocalization(o.output, EntryP10() / "cameras.txt", eo);
  EXPECT_EQ(el.recall[0], 1.0) << LocalizationTable({{"sift, lk", el}});
  fs::remove_all(dir);
}

// The shipped RCM with known poses only: its map takes about a minute here.
INSTANTIATE_TEST_SUITE_P(MapKinds, LocalizeScene,
                         ::testing::Values(SceneRun{"sift", true}, SceneRun{"sift", false},
                                           SceneRun{"rcm", true}),
                         [](const auto& info) {
                           return (info.param.method == "sift" ? std::string("Sift")
                                                               : std::string("Rcm")) +
                                  (info.param.known_poses ? "KnownPoses" : "Reconstructed");
                         });

}  // namespace
}  // namespace rcm
