// rcm sfm end to end on ../shared/data/sfm/entry-P10 with SIFT through
// COLMAP (needs the colmap executable), resume, and the bad inputs.
#include "rcm/sfm/reconstruction.h"

#include <gtest/gtest.h>

#include <fstream>

#include "rcm/sfm/colmap_runner.h"
#include "rcm/sfm/sfm_evaluation.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

bool HaveColmap() {
  ColmapRunner r;
  return r.Available();
}

fs::path EntryP10() { return testing::SharedDir() / "data" / "sfm" / "entry-P10"; }

// The scene's images copied with one corrupt file beside them.
fs::path ImagesWithACorruptOne(const fs::path& dir) {
  const fs::path images = dir / "images";
  fs::create_directories(images);
  for (const auto& e : fs::directory_iterator(EntryP10() / "images")) {
    fs::copy_file(e.path(), images / e.path().filename());
  }
  std::ofstream(images / "zz_corrupt.jpg") << "not a jpeg";
  return images;
}

TEST(Reconstruction, SiftOnEntryP10RegistersEveryImageAndResumes) {
  RCM_REQUIRE_SHARED_DIR();
  if (!HaveColmap()) GTEST_SKIP() << "colmap is not installed (apt install colmap)";
  const auto dir = testing::TempDir("sfm_sift");
  SfmOptions o;
  o.images = ImagesWithACorruptOne(dir).string();
  o.output = (dir / "out").string();
  o.method = "sift";
  o.matcher.resize_long_side = 640;
  o.threads = 2;
  const SfmResult r = RunSfm(o);
  EXPECT_EQ(r.images.size(), 10u);
  ASSERT_EQ(r.skipped.size(), 1u);
  EXPECT_NE(r.skipped[0].find("zz_corrupt.jpg"), std::string::npos);
  EXPECT_EQ(r.pairs, 45);
  EXPECT_EQ(r.pairs_matched, 45);
  EXPECT_EQ(r.extractions, 10);  // each image once: all ten fit the cache
  EXPECT_EQ(r.registered, 10);
  EXPECT_TRUE(fs::exists(dir / "out" / "keypoints" / "entry-P10_0009.png.txt"));
  EXPECT_GT(r.verified_matches, 1000);
  ASSERT_EQ(r.track_reports.size(), 3u);  // SIFT: the same tracks in every mode
  EXPECT_EQ(r.track_reports[0].tracks, r.track_reports[2].tracks);
  for (const char* f : {"cameras.txt", "images.txt", "points3D.txt"}) {
    EXPECT_TRUE(fs::exists(dir / "out" / "sparse" / f)) << f;
  }
  const SfmEvaluation e = EvaluateSfm(dir / "out", EntryP10() / "cameras.txt");
  EXPECT_EQ(e.registered, 10);
  EXPECT_LT(e.position_error_median_m, 0.05);
  EXPECT_LT(e.rotation_error_median_deg, 1.0);

  // The folder is in use: refused without --resume or --overwrite.
  testing::ExpectError([&] { RunSfm(o); }, "pass --overwrite");
  // Resume: every pair's matches are read back, none matched again.
  o.resume = true;
  const SfmResult again = RunSfm(o);
  EXPECT_EQ(again.pairs_resumed, 45);
  EXPECT_EQ(again.pairs_matched, 0);
  EXPECT_EQ(again.extractions, 0);  // keypoints read back too: no image decoded for matching
  EXPECT_EQ(again.registered, 10);
  // Resuming with other matcher settings is refused.
  o.matcher.resize_long_side = 800;
  testing::ExpectError([&] { RunSfm(o); }, "its settings (run.json) differ");
}

TEST(Reconstruction, BadInput) {
  const auto dir = testing::TempDir("sfm_bad");
  SfmOptions o;
  o.method = "sift";
  o.images = (dir / "no_such_folder").string();
  o.output = (dir / "out").string();
  testing::ExpectError([&] { RunSfm(o); }, "image folder");
  fs::create_directories(dir / "two");
  std::ofstream(dir / "two" / "a.png") << "broken";
  std::ofstream(dir / "two" / "b.png") << "broken";
  o.images = (dir / "two").string();
  testing::ExpectError([&] { RunSfm(o); }, "fewer than two readable images");
  o.method = "surf";
  testing::ExpectError([&] { o.Check(); }, "unknown method 'surf'");
  o.method = "sift";
  o.resume = o.overwrite = true;
  testing::ExpectError([&] { o.Check(); }, "exclude each other");
}

TEST(Reconstruction, PairsFileNamingMissingImages) {
  RCM_REQUIRE_SHARED_DIR();
  const auto dir = testing::TempDir("sfm_pairs");
  std::ofstream(dir / "pairs.txt") << "entry-P10_0000.png entry-P10_0099.png\n";
  SfmOptions o;
  o.method = "sift";
  o.images = (EntryP10() / "images").string();
  o.output = (dir / "out").string();
  o.pairs = (dir / "pairs.txt").string();
  testing::ExpectError([&] { RunSfm(o); }, "image 'entry-P10_0099.png' is not among the images");
  EXPECT_FALSE(fs::exists(dir / "out"));  // nothing written
}

}  // namespace
}  // namespace rcm
