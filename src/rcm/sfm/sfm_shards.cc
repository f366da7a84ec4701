#include "rcm/sfm/sfm_shards.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <list>
#include <map>
#include <set>

#include "rcm/eval/runner.h"
#include "rcm/matching/match_io.h"
#include "rcm/sfm/pair_matching.h"
#include "rcm/util/check.h"

namespace rcm {

namespace fs = std::filesystem;

std::string SfmKeypointFileName(const std::string& name) { return SafeFileName(name) + ".txt"; }

std::vector<SfmShard> ShardSfmPairs(const std::vector<ImagePair>& pairs, int block_images) {
  RCM_CHECK(block_images >= 1, "block_images must be >= 1, got ", block_images);
  std::map<std::pair<int, int>, SfmShard> by_blocks;
  for (const ImagePair& p : pairs) {
    const int a = p.first / block_images, b = p.second / block_images;
    by_blocks[{std::min(a, b), std::max(a, b)}].pairs.push_back(p);
  }
  std::vector<SfmShard> shards;
  for (auto& [blocks, shard] : by_blocks) {
    shard.index = static_cast<int>(shards.size());
    shards.push_back(std::move(shard));
  }
  return shards;
}

int64_t ShardImageVisits(const std::vector<SfmShard>& shards) {
  int64_t visits = 0;
  for (const SfmShard& s : shards) {
    std::set<int> images;
    for (const ImagePair& p : s.pairs) images.insert({p.first, p.second});
    visits += static_cast<int64_t>(images.size());
  }
  return visits;
}

namespace {

// An LRU of image indices in [0, images), as ImageSetMatcher's cache.
class ImageLruSimulation {
 public:
  ImageLruSimulation(int capacity, int images) : capacity_(capacity), cached_(images, 0) {}
  // Uses image i; true on a miss.
  bool Use(int i) {
    if (cached_[i]) {
      order_.erase(std::find(order_.begin(), order_.end(), i));
      order_.push_front(i);
      return false;
    }
    order_.push_front(i);
    cached_[i] = 1;
    if (static_cast<int>(order_.size()) > capacity_) {
      cached_[order_.back()] = 0;
      order_.pop_back();
    }
    return true;
  }
  bool Has(int i) const { return cached_[i] != 0; }
  const std::list<int>& images() const { return order_; }  // most recent first

 private:
  int capacity_;
  std::list<int> order_;
  std::vector<char> cached_;
};

// One more than the largest image index; throws on a negative one.
int ImageCount(const std::vector<ImagePair>& pairs) {
  int n = 0;
  for (const ImagePair& p : pairs) {
    RCM_CHECK(p.first >= 0 && p.second >= 0, "pair (", p.first, ", ", p.second,
              ") has a negative image index");
    n = std::max({n, p.first + 1, p.second + 1});
  }
  return n;
}

}  // namespace

std::vector<ImagePair> OrderPairsForCache(const std::vector<ImagePair>& pairs, int cache_images) {
  RCM_CHECK(cache_images >= 1, "cache_images must be >= 1, got ", cache_images);
  const int n = ImageCount(pairs);
  // Each image's pairs still to order.
  std::vector<std::set<size_t>> left(n);
  for (size_t k = 0; k < pairs.size(); ++k) {
    left[pairs[k].first].insert(k);
    left[pairs[k].second].insert(k);
  }
  std::vector<bool> done(pairs.size(), false);
  size_t first_left = 0;
  std::vector<int> gain(n, 0), touched;  // per image: its pairs to the cached images
  std::vector<size_t> gain_pair(n, 0);
  ImageLruSimulation cache(cache_images, n);
  std::vector<ImagePair> out;
  out.reserve(pairs.size());
  const auto other = [&](size_t k, int i) {
    return pairs[k].first == i ? pairs[k].second : pairs[k].first;
  };
  while (out.size() < pairs.size()) {
    size_t pick = pairs.size();
    // Both images cached (the most recent image's pairs first).
    for (const int a : cache.images()) {
      for (const size_t k : left[a]) {
        if (cache.Has(other(k, a))) {
          pick = k;
          break;
        }
      }
      if (pick < pairs.size()) break;
    }
    if (pick == pairs.size()) {
      // One image cached: bring in the image with the most pairs to the
      // cached ones (the lowest index of equals; its first such pair).
      touched.clear();
      for (const int a : cache.images()) {
        for (const size_t k : left[a]) {
          const int b = other(k, a);
          if (gain[b] == 0) touched.push_back(b), gain_pair[b] = k;
          ++gain[b];
          gain_pair[b] = std::min(gain_pair[b], k);
        }
      }
      std::sort(touched.begin(), touched.end());
      int best = 0;
      for (const int b : touched) {
        if (gain[b] > best) best = gain[b], pick = gain_pair[b];
        gain[b] = 0;
      }
    }
    if (pick == pairs.size()) {
      while (done[first_left]) ++first_left;
      pick = first_left;
    }
    done[pick] = true;
    const auto [i, j] = pairs[pick];
    left[i].erase(pick);
    left[j].erase(pick);
    cache.Use(i);
    cache.Use(j);
    out.push_back(pairs[pick]);
  }
  return out;
}

int64_t CacheMisses(const std::vector<ImagePair>& pairs, int cache_images) {
  RCM_CHECK(cache_images >= 1, "cache_images must be >= 1, got ", cache_images);
  ImageLruSimulation cache(cache_images, ImageCount(pairs));
  int64_t misses = 0;
  for (const auto& [i, j] : pairs) misses += cache.Use(i) + cache.Use(j);
  return misses;
}

SfmShardResult MatchSfmShard(const SfmShard& shard, const std::vector<std::string>& names,
                             const std::string& method, ImageSetMatcher& matcher,
                             const std::function<void(const SfmShardFile&)>& sink) {
  SfmShardResult r;
  r.index = shard.index;
  const ImageSetMatcherStats before = matcher.stats();
  const auto start = std::chrono::steady_clock::now();
  const auto emit = [&](SfmShardFile file) {
    if (sink) {
      sink(file);
    } else {
      r.files.push_back(std::move(file));
    }
  };
  std::set<int> keypoints_done;
  for (const ImagePair& p : shard.pairs) {
    RCM_CHECK(p.first >= 0 && p.second >= 0 && p.first < static_cast<int>(names.size()) &&
                  p.second < static_cast<int>(names.size()),
              "shard ", shard.index, ": pair (", p.first, ", ", p.second, ") is outside the ",
              names.size(), " images");
    const std::string& name0 = names[p.first];
    const std::string& name1 = names[p.second];
    try {
      const Matches m = matcher.Match(p.first, p.second);
      MatchFileInfo info;
      info.method = method;
      info.image0 = name0;
      info.image1 = name1;
      const cv::Size s0 = matcher.Size(p.first), s1 = matcher.Size(p.second);
      info.size0 = {s0.width, s0.height};
      info.size1 = {s1.width, s1.height};
      const std::string path = std::string(kSfmMatchesDir) + "/" + PairMatchFileName(name0, name1);
      emit({path, FormatMatches(path, m, info)});
      ++r.pairs_matched;
      // The images' keypoints while they are still in the matcher's cache.
      for (const int i : {p.first, p.second}) {
        if (!keypoints_done.insert(i).second) continue;
        emit({std::string(kSfmKeypointsDir) + "/" + SfmKeypointFileName(names[i]),
              FormatKeypoints(matcher.Keypoints(i), names[i])});
      }
    } catch (const std::exception& e) {
      r.errors.push_back(name0 + " " + name1 + ": " + e.what());
    }
  }
  const ImageSetMatcherStats& after = matcher.stats();
  r.stats.pairs = after.pairs - before.pairs;
  r.stats.extractions = after.extractions - before.extractions;
  r.stats.cache_hits = after.cache_hits - before.cache_hits;
  r.stats.zoomed = after.zoomed - before.zoomed;
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return r;
}

void StoreSfmShardFiles(const std::string& output, const std::vector<SfmShardFile>& files) {
  for (const SfmShardFile& f : files) {
    const fs::path rel(f.path);
    const fs::path folder = rel.parent_path();
    // Only the two folders, and a plain file name in them: a result never
    // writes anywhere else in the output folder.
    RCM_CHECK((folder == kSfmMatchesDir || folder == kSfmKeypointsDir) &&
                  rel.filename() == rel.filename().lexically_normal() &&
                  rel.filename() != ".." && rel.filename() != "." && !rel.filename().empty(),
              "shard file '", f.path, "' is not in ", kSfmMatchesDir, "/ or ", kSfmKeypointsDir,
              "/ of the output folder");
    const fs::path dir = fs::path(output) / folder;
    std::error_code ec;
    fs::create_directories(dir, ec);
    WriteFileWhole((dir / rel.filename()).string(), f.bytes);
  }
}

}  // namespace rcm
