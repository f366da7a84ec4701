// The image-set matcher reuses per-image work and gives the plain matcher's
// matches, pair by pair, also when its cache is too small for the set.
#include "rcm/matching/image_set_matcher.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <filesystem>
#include <map>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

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

// RCM-Lite on the parity fixture's random weights, small enough to be quick.
MatcherOptions LiteRandomWeights() {
  MatcherOptions o;
  o.method = MatcherMethod::kRcmLite;
  o.weights = (testing::SharedDir() / "parity" / "rcm_lite_random_weights.safetensors").string();
  o.resize_long_side = 320;
  o.max_keypoints = 512;
  return o;
}

TEST(ImageSetMatcher, RcmLiteEqualsThePlainMatcher) {
  RCM_REQUIRE_SHARED_DIR();
  if (!fs::exists(kSamples / "box.png")) GTEST_SKIP() << "opencv-doc samples missing";
  CheckAgainstPlain(LiteRandomWeights());
}

// With a source offset the cached path moves the same points, and an image's
// keypoints stay exactly its source points (BuildTracks relies on it).
TEST(ImageSetMatcher, RcmLiteWithSourceOffsetEqualsThePlainMatcher) {
  RCM_REQUIRE_SHARED_DIR();
  if (!fs::exists(kSamples / "box.png")) GTEST_SKIP() << "opencv-doc samples missing";
  MatcherOptions o = LiteRandomWeights();
  o.source_offset = std::array<float, 2>{0.25f, -0.375f};
  CheckAgainstPlain(o);
}

// RCM's semi-sparse form with given source keypoints: given the image's own
// detected keypoints, it is the plain matching of an unswitched pair; every
// match's source point is one of the given keypoints; a pair the switcher
// would switch keeps image 0 as the source; SIFT has no such form. The
// keypoints as detected (no source offset): an offset would move the
// detected keypoints, and the network given the moved points sees other
// positions than its detector's.
TEST(ImageSetMatcher, RcmWithGivenSourceKeypoints) {
  if (!fs::exists(kSamples / "box.png")) GTEST_SKIP() << "opencv-doc samples missing";
  MatcherOptions o;
  o.method = MatcherMethod::kRcm;
  o.resize_long_side = 320;
  o.max_keypoints = 512;
  o.source_offset = std::array<float, 2>{0.f, 0.f};
  // Given keypoints take no epipolar-guided pass: the plain matches to equal
  // are those without it (the shipped weights carry one).
  o.epipolar_band = 0.f;
  ImageSetMatcherOptions so;
  so.matcher = o;
  auto set = CreateImageSetMatcher(SampleSet(), so);
  for (const auto& [i, j] : {std::pair<int, int>{0, 1}, {1, 0}}) {
    const Matches plain = set->Match(i, j);
    const std::vector<Point2f> detected = set->Keypoints(i);
    const Matches given = set->MatchWithSourceKeypoints(i, j, detected);
    EXPECT_FALSE(given.switched);
    if (!plain.switched) {
      ExpectSame(given, plain, "detected keypoints given");
    } else {
      EXPECT_GT(given.size(), 0u) << "switched pair, image " << i << " kept as the source";
    }
    // A subset at sub-pixel positions: the matches' source points are among them.
    std::vector<Point2f> some;
    for (size_t k = 0; k < detected.size(); k += 3) some.push_back({detected[k].x + 0.3f, detected[k].y - 0.4f});
    some.push_back({-50.f, 10.f});  // outside the image: dropped
    const Matches m = set->MatchWithSourceKeypoints(i, j, some);
    ASSERT_GT(m.size(), 0u);
    for (size_t k = 0; k < m.size(); ++k) {
      double best = 1e9;
      for (const Point2f& p : some) {
        best = std::min<double>(best, std::hypot(p.x - m.points0[k].x, p.y - m.points0[k].y));
      }
      ASSERT_LT(best, 1e-3) << "match " << k << " is not on a given keypoint";
    }
  }
  EXPECT_EQ(set->MatchWithSourceKeypoints(0, 1, {}).size(), 0u) << "no keypoints, no matches";
  MatcherOptions sift;
  sift.method = MatcherMethod::kSift;
  so.matcher = sift;
  auto sift_set = CreateImageSetMatcher(SampleSet(), so);
  testing::ExpectError([&] { sift_set->MatchWithSourceKeypoints(0, 1, {{1.f, 1.f}}); },
                       "sift has no matching with given source keypoints");
}

// The overlap zoom (the shipped RCM model's zoom_gap, 1.8) over a set: a
// pair whose first pass shows a 2.7x scale gap is zoomed (1.8x at 320 px) and gives the plain
// matcher's matches, from the cache and from scratch; with the gap 0 neither
// zooms. SIFT's set matcher has no zoom and refuses one, and no set matcher
// takes a scale search.
TEST(ImageSetMatcher, RcmZoomsAsThePlainMatcher) {
  if (!fs::exists(kSamples / "graf1.png")) GTEST_SKIP() << "opencv-doc samples missing";
  const fs::path dir = testing::TempDir("image_set_zoom");
  const cv::Mat whole = ReadGrayImage((kSamples / "graf1.png").string());
  cv::Mat zoomed;  // the middle 300x240 enlarged to the whole image's 800x640
  cv::resize(whole(cv::Rect(250, 200, 300, 240)), zoomed, whole.size(), 0, 0, cv::INTER_LINEAR);
  const std::vector<std::string> paths = {(kSamples / "graf1.png").string(),
                                          (dir / "graf1_zoomed.png").string()};
  ASSERT_TRUE(cv::imwrite(paths[1], zoomed));
  MatcherOptions o;
  o.method = MatcherMethod::kRcm;
  o.resize_long_side = 320;
  auto plain = CreateMatcher(o);
  std::map<std::pair<int, int>, Matches> expected;
  for (const auto& [i, j] : {std::pair<int, int>{0, 1}, {1, 0}}) {
    const Matches e = plain->Match(ReadGrayImage(paths[i]), ReadGrayImage(paths[j]));
    // 1.49 with the shipped epipolar-guided pass, 1.81 without it.
    EXPECT_GT(e.zoom, 1.2) << "the pair was expected to zoom";
    expected[std::make_pair(i, j)] = e;
  }
  for (const bool reuse : {true, false}) {
    ImageSetMatcherOptions so;
    so.matcher = o;
    so.reuse = reuse;
    auto set = CreateImageSetMatcher(paths, so);
    for (const auto& [pair, e] : expected) {
      const Matches m = set->Match(pair.first, pair.second);
      EXPECT_EQ(m.zoom, e.zoom);
      ExpectSame(m, e, "zoomed pair " + std::to_string(pair.first) + "/" +
                           std::to_string(pair.second) + (reuse ? ", cached" : ", from scratch"));
      if (!reuse) break;  // from scratch is the plain matcher: one pair shows it
    }
  }
  o.zoom_gap = 0.f;
  ImageSetMatcherOptions so;
  so.matcher = o;
  auto unzoomed = CreateImageSetMatcher(paths, so);
  const Matches m = unzoomed->Match(0, 1);
  EXPECT_EQ(m.zoom, 1.0);
  ExpectSame(m, CreateMatcher(o)->Match(whole, zoomed), "gap 0");

  so.matcher.method = MatcherMethod::kSift;
  so.matcher.zoom_gap = 2.f;
  testing::ExpectError([&] { CreateImageSetMatcher(paths, so); },
                       "runs with rcm and rcm-lite only, not sift");
  so.matcher.zoom_gap.reset();
  so.matcher.scale_search = {2.0};
  testing::ExpectError([&] { CreateImageSetMatcher(paths, so); },
                       "an image set matcher has none");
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
