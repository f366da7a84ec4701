#include "rcm/sfm/tracks.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>
#include <unordered_map>

#include "rcm/util/check.h"

namespace rcm {

TrackMerging ParseTrackMerging(const std::string& name) {
  if (name == "none") return TrackMerging::kNone;
  if (name == "quantize") return TrackMerging::kQuantize;
  if (name == "snap") return TrackMerging::kSnap;
  RCM_THROW("unknown track merging '", name, "' (none, quantize or snap)");
}

std::string TrackMergingName(TrackMerging merging) {
  switch (merging) {
    case TrackMerging::kNone: return "none";
    case TrackMerging::kQuantize: return "quantize";
    case TrackMerging::kSnap: return "snap";
  }
  return "?";
}

void TrackOptions::Check() const {
  RCM_CHECK(snap_radius > 0 && std::isfinite(snap_radius), "snap_radius must be > 0, got ",
            snap_radius);
  RCM_CHECK(merge_radius > 0 && std::isfinite(merge_radius), "merge_radius must be > 0, got ",
            merge_radius);
}

namespace {

uint64_t ExactKey(const Point2f& p) {
  uint32_t x, y;
  std::memcpy(&x, &p.x, 4);
  std::memcpy(&y, &p.y, 4);
  return (static_cast<uint64_t>(x) << 32) | y;
}

// Points in square cells of side `radius`, for nearest-within-radius queries.
class PointGrid {
 public:
  explicit PointGrid(double radius) : radius_(radius) {}
  void Add(const Point2f& p, uint32_t index) { cells_[Cell(p.x, p.y)].push_back({p, index}); }
  // The index of the nearest point within the radius, or -1.
  int64_t Nearest(const Point2f& p) const {
    const int64_t cx = CellOf(p.x), cy = CellOf(p.y);
    double best = radius_ * radius_;
    int64_t found = -1;
    for (int64_t dy = -1; dy <= 1; ++dy) {
      for (int64_t dx = -1; dx <= 1; ++dx) {
        const auto it = cells_.find(Key(cx + dx, cy + dy));
        if (it == cells_.end()) continue;
        for (const auto& e : it->second) {
          const double d = (e.p.x - p.x) * (e.p.x - p.x) + (e.p.y - p.y) * (e.p.y - p.y);
          if (d <= best && (found < 0 || d < best || e.index < found)) {
            best = d;
            found = e.index;
          }
        }
      }
    }
    return found;
  }

 private:
  struct Entry {
    Point2f p;
    uint32_t index;
  };
  int64_t CellOf(float v) const { return static_cast<int64_t>(std::floor(v / radius_)); }
  static uint64_t Key(int64_t x, int64_t y) {
    return (static_cast<uint64_t>(x + (1ll << 31)) << 32) ^ static_cast<uint64_t>(y + (1ll << 31));
  }
  uint64_t Cell(float x, float y) const { return Key(CellOf(x), CellOf(y)); }
  double radius_;
  std::unordered_map<uint64_t, std::vector<Entry>> cells_;
};

// The keypoint table of one image.
class ImageKeypoints {
 public:
  ImageKeypoints(const std::vector<Point2f>& detected, const TrackOptions& o)
      : options_(o), points_(detected), detected_grid_(o.snap_radius), extra_grid_(o.merge_radius) {
    for (uint32_t k = 0; k < detected.size(); ++k) {
      exact_.emplace(ExactKey(detected[k]), k);  // the first of equal positions wins
      detected_grid_.Add(detected[k], k);
    }
  }

  uint32_t Resolve(const Point2f& p) {
    const auto it = exact_.find(ExactKey(p));
    if (it != exact_.end()) return it->second;
    if (options_.merging == TrackMerging::kSnap) {
      const int64_t k = detected_grid_.Nearest(p);
      if (k >= 0) return static_cast<uint32_t>(k);
    }
    if (options_.merging != TrackMerging::kNone) {
      const int64_t k = extra_grid_.Nearest(p);
      if (k >= 0) return static_cast<uint32_t>(k);
    }
    const auto k = static_cast<uint32_t>(points_.size());
    points_.push_back(p);
    extra_grid_.Add(p, k);
    return k;
  }
  std::vector<Point2f>& points() { return points_; }

 private:
  TrackOptions options_;
  std::vector<Point2f> points_;
  std::unordered_map<uint64_t, uint32_t> exact_;
  PointGrid detected_grid_, extra_grid_;
};

struct UnionFind {
  std::vector<int64_t> parent;
  int64_t Find(int64_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void Join(int64_t a, int64_t b) {
    a = Find(a), b = Find(b);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);
  }
};

}  // namespace

TrackGraph BuildTracks(const std::vector<std::vector<Point2f>>& detected,
                       const std::vector<PairMatches>& pairs, const TrackOptions& options) {
  options.Check();
  const int n = static_cast<int>(detected.size());
  std::vector<ImageKeypoints> images;
  images.reserve(n);
  for (const auto& d : detected) images.emplace_back(d, options);
  TrackGraph g;
  for (const PairMatches& pm : pairs) {
    const auto [a, b] = pm.pair;
    RCM_CHECK(a >= 0 && a < n && b >= 0 && b < n && a != b, "pair (", a, ", ", b,
              ") outside the ", n, " images");
    const Matches& m = pm.matches;
    RCM_CHECK(m.points1.size() == m.size() && m.confidence.size() == m.size(),
              "pair (", a, ", ", b, "): points and confidences of different lengths");
    g.raw_matches += static_cast<int64_t>(m.size());
    std::vector<std::array<uint32_t, 2>> resolved(m.size());
    for (size_t k = 0; k < m.size(); ++k) {
      resolved[k] = {images[a].Resolve(m.points0[k]), images[b].Resolve(m.points1[k])};
    }
    // One-to-one within the pair, most confident first (stable: ties keep order).
    std::vector<size_t> order(m.size());
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(),
                     [&](size_t x, size_t y) { return m.confidence[x] > m.confidence[y]; });
    std::unordered_map<uint32_t, bool> used0, used1;
    std::vector<size_t> kept_raw;
    for (size_t k : order) {
      if (used0.count(resolved[k][0]) || used1.count(resolved[k][1])) continue;
      used0[resolved[k][0]] = true;
      used1[resolved[k][1]] = true;
      kept_raw.push_back(k);
    }
    std::sort(kept_raw.begin(), kept_raw.end(),
              [&](size_t x, size_t y) { return resolved[x] < resolved[y]; });
    std::vector<std::array<uint32_t, 2>> kept;
    std::vector<float> kept_confidence;
    for (size_t k : kept_raw) {
      kept.push_back(resolved[k]);
      kept_confidence.push_back(m.confidence[k]);
    }
    g.kept_matches += static_cast<int64_t>(kept.size());
    g.matches.push_back(std::move(kept));
    g.confidence.push_back(std::move(kept_confidence));
  }
  for (auto& im : images) g.keypoints.push_back(std::move(im.points()));

  // Tracks over (image, keypoint) nodes.
  std::vector<int64_t> offset(n + 1, 0);
  for (int i = 0; i < n; ++i) offset[i + 1] = offset[i] + static_cast<int64_t>(g.keypoints[i].size());
  UnionFind uf;
  uf.parent.resize(offset[n]);
  std::iota(uf.parent.begin(), uf.parent.end(), 0);
  std::vector<bool> observed(offset[n], false);
  for (size_t p = 0; p < pairs.size(); ++p) {
    const auto [a, b] = pairs[p].pair;
    for (const auto& ab : g.matches[p]) {
      const int64_t x = offset[a] + ab[0], y = offset[b] + ab[1];
      observed[x] = observed[y] = true;
      uf.Join(x, y);
    }
  }
  // A track's length is the number of images it reaches (a component with
  // two keypoints in one image is one inconsistent track, not a longer one).
  std::unordered_map<int64_t, std::vector<int>> images_of;
  for (int i = 0; i < n; ++i) {
    for (int64_t v = offset[i]; v < offset[i + 1]; ++v) {
      if (!observed[v]) continue;
      auto& list = images_of[uf.Find(v)];
      if (list.empty() || list.back() != i) list.push_back(i);
    }
  }
  int64_t nodes = 0;
  for (const auto& kv : images_of) {
    if (kv.second.size() >= 2) {
      ++g.tracks;
      nodes += static_cast<int64_t>(kv.second.size());
    }
  }
  g.track_length_mean = g.tracks > 0 ? static_cast<double>(nodes) / g.tracks : 0.0;
  return g;
}

}  // namespace rcm
