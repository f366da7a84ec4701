// The image-set matcher reuses per-image work and gives the plain matcher's
// matches, pair by pair, also when its cache is too small for the set.
#include "rcm/matching/image_set_matcher.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "rcm/io/image.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

const fs::path kSamples = "/usr/share/doc/opencv-doc/examples/data";

std::vector<std::string> SampleSet() {
  std::vector<std::string> paths;
  for (const char* name : {"graf1.png", "graf3.png", "box.png"}) {
    paths.push_back((kSamples / name).string());
  }
  return paths;
}

void ExpectSame(const Matches& a, const Matches& b, const std::string& what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  for (size_t k = 0; k < a.size(); ++k) {
    ASSERT_EQ(a.points0[k].x, b.points0[k].x) << what << " match " << k;
    ASSERT_EQ(a.points0[k].y, b.points0[k].y) << what << " match " << k;
    ASSERT_EQ(a.points1[k].x, b.points1[k].x) << what << " match " << k;
    ASSERT_EQ(a.points1[k].y, b.points1[k].y) << what << " match " << k;
    ASSERT_EQ(a.confidence[k], b.confidence[k]) << what << " match " << k;
  }
  EXPECT_EQ(a.switched, b.switched) << what;
}

// Every ordered pair of the set, cached (cache of 2 for 3 images: evictions
// happen) against CreateMatcher on the two files.
void CheckAgainstPlain(const MatcherOptions& options) {
  const auto paths = SampleSet();
  ImageSetMatcherOptions o;
  o.matcher = options;
  o.cache_images = 2;
  auto set = CreateImageSetMatcher(paths, o);
  auto plain = CreateMatcher(options);
  int pairs = 0;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      if (i == j) continue;
      const Matches expected = plain->Match(ReadGrayImage(paths[i]), ReadGrayImage(paths[j]));
      ExpectSame(set->Match(i, j), expected, paths[i] + " / " + paths[j]);
      ++pairs;
    }
  }
  EXPECT_EQ(set->stats().pairs, pairs);
  EXPECT_LT(set->stats().extractions, 2 * pairs);  // reused, not recomputed per pair
  EXPECT_GT(set->stats().cache_hits, 0);
  EXPECT_EQ(set->Size(2), ReadGrayImage(paths[2]).size());
  // An image's own keypoints are what it gives as a source.
  const Matches m = plain->Match(ReadGrayImage(paths[0]), ReadGrayImage(paths[1]));
  if (!m.switched) {
    const auto k = set->Keypoints(0);
    ASSERT_EQ(k.size(), m.source_keypoints.size());
    for (size_t q = 0; q < k.size(); ++q) EXPECT_EQ(k[q].x, m.source_keypoints[q].x);
  }
  testing::ExpectError([&] { set->Match(0, 3); }, "image index 3 out of range");
}

TEST(ImageSetMatcher, SiftEqualsThePlainMatcher) {
  if (!fs::exists(kSamples / "box.png")) GTEST_SKIP() << "opencv-doc samples missing";
  MatcherOptions o;
  o.method = MatcherMethod::kSift;
  o.max_features = 1000;
  CheckAgainstPlain(o);
}

TEST(ImageSetMatcher, RcmLiteEqualsThePlainMatcher) {
  RCM_REQUIRE_SHARED_DIR();
  if (!fs::exists(kSamples / "box.png")) GTEST_SKIP() << "opencv-doc samples missing";
  MatcherOptions o;
  o.method = MatcherMethod::kRcmLite;
  o.weights = (testing::SharedDir() / "parity" / "rcm_lite_random_weights.safetensors").string();
  o.resize_long_side = 320;
  o.max_keypoints = 512;
  CheckAgainstPlain(o);
}

TEST(ImageSetMatcher, UnreadableImageIsAnError) {
  MatcherOptions o;
  o.method = MatcherMethod::kOrb;
  ImageSetMatcherOptions so;
  so.matcher = o;
  const auto missing = testing::TempDir("image_set_missing");  // empty: the images do not exist
  auto set = CreateImageSetMatcher({(missing / "a.png").string(), (missing / "b.png").string()}, so);
  testing::ExpectError([&] { set->Match(0, 1); }, "a.png does not exist");
  so.cache_images = 0;
  testing::ExpectError([&] { so.Check(); }, "cache_images must be >= 1");
}

}  // namespace
}  // namespace rcm
