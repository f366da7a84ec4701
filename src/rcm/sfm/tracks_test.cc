// Track building on hand-made semi-sparse matches: source points are
// detected keypoints exactly, target points land near them.
#include "rcm/sfm/tracks.h"

#include <gtest/gtest.h>

#include "rcm/util/testing.h"

namespace rcm {
namespace {

// Three images see the same 4 points; each has them as detected keypoints
// (at slightly different detector positions per image).
std::vector<std::vector<Point2f>> Detected() {
  return {{{10, 10}, {50, 10}, {10, 50}, {50, 50}},
          {{20, 20}, {60, 20}, {20, 60}, {60, 60}},
          {{30, 30}, {70, 30}, {30, 70}, {70, 70}}};
}

Matches Semi(const std::vector<Point2f>& source, const std::vector<Point2f>& target_near,
              float dx, float dy, bool source_is_0) {
  Matches m;
  for (size_t k = 0; k < source.size(); ++k) {
    const Point2f t{target_near[k].x + dx, target_near[k].y + dy};
    m.points0.push_back(source_is_0 ? source[k] : t);
    m.points1.push_back(source_is_0 ? t : source[k]);
    m.confidence.push_back(0.9f);
  }
  return m;
}

// 0–1 with 0 as source, 1–2 with 2 as source, 0–2 with 0 as source; target
// points off their keypoints by about a pixel, differently per pair.
std::vector<PairMatches> Pairs() {
  const auto d = Detected();
  return {{{0, 1}, Semi(d[0], d[1], 0.7f, -0.4f, true)},
          {{1, 2}, Semi(d[2], d[1], -0.5f, 0.6f, false)},
          {{0, 2}, Semi(d[0], d[2], 0.3f, 0.9f, true)}};
}

TEST(Tracks, SnappingJoinsTheTracksThatSemiSparseMatchesBreak) {
  TrackOptions o;
  o.merging = TrackMerging::kSnap;
  const TrackGraph snap = BuildTracks(Detected(), Pairs(), o);
  EXPECT_EQ(snap.tracks, 4);
  EXPECT_DOUBLE_EQ(snap.track_length_mean, 3.0);  // every point seen in all three images
  for (const auto& k : snap.keypoints) EXPECT_EQ(k.size(), 4u);  // nothing added
  EXPECT_EQ(snap.kept_matches, 12);
  EXPECT_DOUBLE_EQ(snap.kept_share(), 1.0);

  o.merging = TrackMerging::kNone;
  const TrackGraph none = BuildTracks(Detected(), Pairs(), o);
  // Image 1 is only ever a target: its points never join, so its two pairs
  // give separate observations and tracks are shorter.
  EXPECT_LT(none.track_length_mean, snap.track_length_mean);
  EXPECT_EQ(none.keypoints[1].size(), 4u + 8u);

  o.merging = TrackMerging::kQuantize;
  o.merge_radius = 2.0;
  const TrackGraph quant = BuildTracks(Detected(), Pairs(), o);
  // Image 1's target points of two pairs are within 2 px of each other: merged.
  EXPECT_EQ(quant.keypoints[1].size(), 4u + 4u);
  EXPECT_GE(quant.track_length_mean, none.track_length_mean);
  EXPECT_LE(quant.track_length_mean, snap.track_length_mean);
}

TEST(Tracks, OneToOneWithinAPairKeepsTheMostConfident) {
  Matches m;
  // Two source keypoints of image 0 land on the same keypoint of image 1.
  m.points0 = {{10, 10}, {50, 10}};
  m.points1 = {{20.5f, 20.2f}, {20.8f, 19.9f}};
  m.confidence = {0.4f, 0.8f};
  TrackOptions o;
  const TrackGraph g = BuildTracks(Detected(), {{{0, 1}, m}}, o);
  EXPECT_EQ(g.raw_matches, 2);
  EXPECT_EQ(g.kept_matches, 1);
  ASSERT_EQ(g.matches[0].size(), 1u);
  EXPECT_EQ(g.matches[0][0], (std::array<uint32_t, 2>{1, 0}));  // the 0.8 one
}

TEST(Tracks, ClassicalMatchesAreKeypointsInEveryMode) {
  Matches m;
  const auto d = Detected();
  m.points0 = d[0];
  m.points1 = d[1];
  m.confidence = {1, 1, 1, 1};
  for (auto mode : {TrackMerging::kNone, TrackMerging::kQuantize, TrackMerging::kSnap}) {
    TrackOptions o;
    o.merging = mode;
    const TrackGraph g = BuildTracks(d, {{{0, 1}, m}}, o);
    EXPECT_EQ(g.keypoints[0].size(), 4u);
    EXPECT_EQ(g.keypoints[1].size(), 4u);
    EXPECT_EQ(g.tracks, 4);
  }
}

TEST(Tracks, BadInput) {
  TrackOptions o;
  testing::ExpectError([&] { BuildTracks(Detected(), {{{0, 3}, Matches{}}}, o); }, "outside the 3 images");
  o.snap_radius = 0;
  testing::ExpectError([&] { BuildTracks(Detected(), {}, o); }, "snap_radius must be > 0");
  EXPECT_EQ(ParseTrackMerging("snap"), TrackMerging::kSnap);
  testing::ExpectError([] { ParseTrackMerging("all"); }, "unknown track merging 'all'");
}

}  // namespace
}  // namespace rcm
