// rcm sfm's pair matching as shards that any scheduler can run (issue 19):
// Dask from Python (python/rcm/distributed.py), or one process (RunSfm).
//   1. PlanSfm (reconstruction.h) on the driver: images, pairs, output folder;
//   2. ShardSfmPairs: the pairs still to match, grouped by blocks of images so
//      that a worker's per-image cache is reused within a shard;
//   3. MatchSfmShard on a worker: the shard's pairs through one
//      ImageSetMatcher (kept between shards), giving files, not side effects:
//      each pair's match file and each touched image's keypoint file, with the
//      bytes a one-process run writes;
//   4. StoreSfmShardFiles on the driver: each file written whole (tmp +
//      rename), so a result is never half read and a shard that runs twice
//      (a worker died) writes the same bytes again;
//   5. FinishSfm (reconstruction.h): the database, verification, mapper.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "rcm/matching/image_set_matcher.h"
#include "rcm/sfm/image_pairs.h"

namespace rcm {

// A part of the pairs of one plan, indices into the plan's images.
struct SfmShard {
  int index = 0;
  std::vector<ImagePair> pairs;
};

// Cuts `pairs` (the plan's pairs still to match, in the plan's order) into
// shards: pair (i, j) goes to the shard of image blocks (i / block_images,
// j / block_images), so a shard touches at most 2 · block_images images.
// Shards in order of their blocks, pairs within a shard in the given order.
// Throws rcm::Error when block_images < 1.
std::vector<SfmShard> ShardSfmPairs(const std::vector<ImagePair>& pairs, int block_images);

// The images each shard touches, summed over shards: the per-image work of
// matching the shards on machines that share nothing (each shard from a cold
// cache), against the number of distinct images one process needs.
int64_t ShardImageVisits(const std::vector<SfmShard>& shards);

// The pairs in an order that reuses a matcher's per-image cache of
// `cache_images` (least recently used out first, as ImageSetMatcher's, each
// pair reading its first image, then its second): next a pair whose two
// images are cached; else one that brings in the image with the most pairs
// left to the cached ones; else the first left in the given order. Each pair
// once, as given (i, j). Throws rcm::Error when cache_images < 1.
std::vector<ImagePair> OrderPairsForCache(const std::vector<ImagePair>& pairs, int cache_images);

// The images such a cache computes for `pairs` in their order (its misses).
int64_t CacheMisses(const std::vector<ImagePair>& pairs, int cache_images);

// One output file of a shard: its path relative to the output folder
// ("matches/A__B.txt", "keypoints/A.txt") and its bytes.
struct SfmShardFile {
  std::string path;
  std::string bytes;
};

struct SfmShardResult {
  int index = 0;
  std::vector<SfmShardFile> files;  // unless a sink took them (MatchSfmShard)
  int pairs_matched = 0;
  std::vector<std::string> errors;  // one per pair that failed: "NAME0 NAME1: why"
  ImageSetMatcherStats stats;       // this shard's share of the matcher's work
  double seconds = 0;
};

// The folder names in the output folder.
constexpr char kSfmMatchesDir[] = "matches";
constexpr char kSfmKeypointsDir[] = "keypoints";
// With --poses: the given cameras as a COLMAP model, the points' triangulation's input.
constexpr char kSfmKnownPosesDir[] = "known_poses";

// The file in keypoints/ that holds image `name`'s detected keypoints:
// SafeFileName(name) + ".txt".
std::string SfmKeypointFileName(const std::string& name);

// Matches the shard's pairs with `matcher` (built over the plan's image paths,
// in the plan's order; `names` are the plan's image names): each pair's
// matches as matches/PairMatchFileName(name0, name1) with `method` in its
// header, and, the first time the shard touches an image, its detected
// keypoints as keypoints/SfmKeypointFileName(name). A pair whose matching throws
// (an unreadable image) is an entry in `errors`, and the others go on. Each
// file goes to `sink` as soon as it is made when one is given (RunSfm writes
// them at once, so an interrupted run keeps them), else into `files`.
SfmShardResult MatchSfmShard(const SfmShard& shard, const std::vector<std::string>& names,
                             const std::string& method, ImageSetMatcher& matcher,
                             const std::function<void(const SfmShardFile&)>& sink = nullptr);

// Writes each file under `output` whole or not at all (WriteFileWhole),
// creating matches/ and keypoints/ when missing. Throws rcm::Error on a path
// outside those two folders (naming it) or a failed write.
void StoreSfmShardFiles(const std::string& output, const std::vector<SfmShardFile>& files);

}  // namespace rcm
