// rcm sfm's shards (issue 19): pairs grouped by image blocks, shards matched
// by separate matchers in any order giving the bytes of one matcher over all
// pairs, a bad image failing only its pairs, and results written only where
// they belong.
#include "rcm/sfm/sfm_shards.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "rcm/io/image.h"
#include "rcm/matching/match_io.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

const fs::path kSamples = "/usr/share/doc/opencv-doc/examples/data";

TEST(SfmShards, PairsGoToTheShardOfTheirImageBlocks) {
  std::vector<ImagePair> pairs;
  for (int i = 0; i < 5; ++i) {
    for (int j = i + 1; j < 5; ++j) pairs.push_back({i, j});
  }
  const auto shards = ShardSfmPairs(pairs, 2);  // blocks {0,1} {2,3} {4}
  ASSERT_EQ(shards.size(), 5u);  // block pairs (0,0) (0,1) (0,2) (1,1) (1,2); (2,2) has none
  size_t total = 0;
  for (size_t s = 0; s < shards.size(); ++s) {
    EXPECT_EQ(shards[s].index, static_cast<int>(s));
    total += shards[s].pairs.size();
  }
  EXPECT_EQ(total, pairs.size());
  EXPECT_EQ(shards[0].pairs, (std::vector<ImagePair>{{0, 1}}));                  // (0, 0)
  EXPECT_EQ(shards[1].pairs, (std::vector<ImagePair>{{0, 2}, {0, 3}, {1, 2}, {1, 3}}));  // (0, 1)
  EXPECT_EQ(shards[2].pairs, (std::vector<ImagePair>{{0, 4}, {1, 4}}));          // (0, 2)
  EXPECT_EQ(ShardImageVisits(shards), 2 + 4 + 3 + 2 + 3);
  EXPECT_EQ(ShardImageVisits(ShardSfmPairs(pairs, 5)), 5);  // one shard: each image once
  EXPECT_TRUE(ShardSfmPairs({}, 3).empty());
  testing::ExpectError([&] { ShardSfmPairs(pairs, 0); }, "block_images must be >= 1");
}

TEST(SfmShards, CacheMissesCountALeastRecentlyUsedCache) {
  // Cache of 2: 0 and 1 in; 2 in, 0 out; 0 in, 1 out; 2 still in.
  EXPECT_EQ(CacheMisses({{0, 1}, {1, 2}, {0, 2}}, 2), 4);
  EXPECT_EQ(CacheMisses({{0, 1}, {1, 2}, {0, 2}}, 3), 3);
  EXPECT_EQ(CacheMisses({}, 1), 0);
  testing::ExpectError([&] { CacheMisses({{0, 1}}, 0); }, "cache_images must be >= 1");
}

// Each pair once, as given; fewer images computed than in the given order.
void ExpectReordered(const std::vector<ImagePair>& pairs, int cache, double max_share) {
  const std::vector<ImagePair> ordered = OrderPairsForCache(pairs, cache);
  std::vector<ImagePair> a = pairs, b = ordered;
  std::sort(a.begin(), a.end());
  std::sort(b.begin(), b.end());
  EXPECT_EQ(a, b);
  EXPECT_LE(CacheMisses(ordered, cache), max_share * CacheMisses(pairs, cache))
      << CacheMisses(ordered, cache) << " against " << CacheMisses(pairs, cache);
}

TEST(SfmShards, PairsAreOrderedToReuseTheCache) {
  std::vector<ImagePair> exhaustive;
  for (int i = 0; i < 12; ++i) {
    for (int j = i + 1; j < 12; ++j) exhaustive.push_back({i, j});
  }
  ExpectReordered(exhaustive, 4, 0.6);  // 37 against 71
  // Retrieval-like pairs: 54 images, each with 10 others at random, in a
  // random order (the buddha benchmark's shape: 239 images computed for 54
  // with a 16-image cache in name order).
  std::mt19937 rng(5);
  std::set<ImagePair> chosen;
  for (int i = 0; i < 54; ++i) {
    for (int k = 0; k < 10; ++k) {
      const int j = static_cast<int>(rng() % 54);
      if (j != i) chosen.insert({std::min(i, j), std::max(i, j)});
    }
  }
  std::vector<ImagePair> retrieval(chosen.begin(), chosen.end());
  std::shuffle(retrieval.begin(), retrieval.end(), rng);
  ExpectReordered(retrieval, 16, 0.3);  // 129 against 663
  // A cache that holds every image computes each once, in any order.
  EXPECT_EQ(CacheMisses(OrderPairsForCache(retrieval, 54), 54), 54);
  EXPECT_TRUE(OrderPairsForCache({}, 3).empty());
  testing::ExpectError([&] { OrderPairsForCache(exhaustive, 0); }, "cache_images must be >= 1");
  testing::ExpectError([&] { OrderPairsForCache({{0, -1}}, 2); }, "negative image index");
}

class SfmShardMatchingTest : public testing::TempDirTest {
 protected:
  void SetUp() override {
    TempDirTest::SetUp();
    if (!fs::exists(kSamples / "graf1.png")) GTEST_SKIP() << "opencv-doc samples not installed";
    fs::create_directories(dir_ / "images");
    for (const char* name : {"graf1.png", "graf3.png", "box.png", "box_in_scene.png"}) {
      cv::Mat image = ReadGrayImage((kSamples / name).string());
      cv::resize(image, image, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
      cv::imwrite(Dir(std::string("images/") + name), image);
      names_.push_back(name);
      paths_.push_back(Dir(std::string("images/") + name));
    }
    options_.matcher.method = MatcherMethod::kOrb;
    for (int i = 0; i < 4; ++i) {
      for (int j = i + 1; j < 4; ++j) pairs_.push_back({i, j});
    }
  }
  std::map<std::string, std::string> Files(const std::vector<SfmShardFile>& files) {
    std::map<std::string, std::string> m;
    for (const auto& f : files) m[f.path] = f.bytes;
    return m;
  }
  std::vector<std::string> names_, paths_;
  std::vector<ImagePair> pairs_;
  ImageSetMatcherOptions options_;
};

TEST_F(SfmShardMatchingTest, ShardsOnSeparateMatchersInAnyOrderGiveOneProcesssBytes) {
  auto one = CreateImageSetMatcher(paths_, options_);
  SfmShard all{0, pairs_};
  const SfmShardResult whole = MatchSfmShard(all, names_, "orb", *one);
  EXPECT_EQ(whole.pairs_matched, 6);
  EXPECT_TRUE(whole.errors.empty());
  EXPECT_EQ(whole.stats.extractions, 4);
  EXPECT_EQ(whole.files.size(), 6u + 4u);  // a match file per pair, a keypoint file per image
  const auto expected = Files(whole.files);
  ASSERT_TRUE(expected.count("matches/graf1.png__box.png.txt"));
  ASSERT_TRUE(expected.count("keypoints/box_in_scene.png.txt"));

  // Blocks of one image: six shards, matched last to first, each on a new matcher.
  auto shards = ShardSfmPairs(pairs_, 1);
  std::reverse(shards.begin(), shards.end());
  std::map<std::string, std::string> got;
  int64_t extractions = 0;
  for (const SfmShard& s : shards) {
    auto m = CreateImageSetMatcher(paths_, options_);
    const SfmShardResult r = MatchSfmShard(s, names_, "orb", *m);
    extractions += r.stats.extractions;
    for (const auto& [path, bytes] : Files(r.files)) {
      if (got.count(path)) {
        EXPECT_EQ(got[path], bytes) << path;  // the same keypoints in every shard
      }
      got[path] = bytes;
    }
  }
  EXPECT_EQ(got, expected);
  EXPECT_EQ(extractions, ShardImageVisits(shards));  // 12: each pair from a cold cache

  // Stored, they read back as complete match and keypoint files.
  StoreSfmShardFiles(Dir("out"), whole.files);
  EXPECT_EQ(ReadMatches(Dir("out/matches/graf1.png__box.png.txt")).info.method, "orb");
  const auto stored = ReadKeypoints(Dir("out/keypoints/box.png.txt"));
  const auto direct = one->Keypoints(2);
  ASSERT_EQ(stored.size(), direct.size());
  for (size_t k = 0; k < direct.size(); ++k) {
    ASSERT_EQ(stored[k].x, direct[k].x);
    ASSERT_EQ(stored[k].y, direct[k].y);
  }
}

TEST_F(SfmShardMatchingTest, AnUnreadableImageFailsOnlyItsPairsAndASinkTakesTheFiles) {
  std::ofstream(paths_[1], std::ios::trunc) << "not a png";  // graf3.png
  auto m = CreateImageSetMatcher(paths_, options_);
  std::vector<std::string> sunk;
  const SfmShardResult r = MatchSfmShard({3, pairs_}, names_, "orb", *m,
                                         [&](const SfmShardFile& f) { sunk.push_back(f.path); });
  EXPECT_EQ(r.index, 3);
  EXPECT_EQ(r.pairs_matched, 3);
  ASSERT_EQ(r.errors.size(), 3u);
  for (const auto& e : r.errors) EXPECT_NE(e.find("graf3.png"), std::string::npos) << e;
  EXPECT_EQ(r.errors[0].rfind("graf1.png graf3.png: ", 0), 0u) << r.errors[0];
  EXPECT_TRUE(r.files.empty());
  EXPECT_EQ(sunk.size(), 3u + 3u);
  EXPECT_EQ(std::count(sunk.begin(), sunk.end(), "keypoints/graf3.png.txt"), 0);
  testing::ExpectError([&] { MatchSfmShard({0, {{0, 9}}}, names_, "orb", *m); },
                       "outside the 4 images");
}

TEST_F(SfmShardMatchingTest, FilesAreStoredOnlyInTheirFolders) {
  for (const char* bad : {"database.db", "matches/../run.json", "../x/matches/a.txt",
                          "sparse/points3D.txt", "matches/"}) {
    testing::ExpectError([&] { StoreSfmShardFiles(Dir("out"), {{bad, "x"}}); },
                         "is not in matches/ or keypoints/");
  }
  EXPECT_FALSE(fs::exists(Dir("out/run.json")));
  EXPECT_FALSE(fs::exists(Dir("x")));
}

}  // namespace
}  // namespace rcm
