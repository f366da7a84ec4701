// Matching many pairs among one set of images (rcm sfm): the per-image work
// (loading, resizing and, for RCM, the extractor: encoder, detector,
// descriptor head, decoder; for SIFT/ORB/AKAZE and ALIKE, detection and
// description) is done once per image and kept in an LRU cache, and only the
// per-pair part (RCM: view switcher, attention, assignment, fine stage;
// classical: the ratio-test matching; ALIKE: mutual nearest neighbours) runs
// per pair. The matches equal those of the plain
// Matcher on the same two files (tested).
#pragma once

#include <cstdint>
#include <list>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "rcm/matching/matcher.h"

namespace rcm {

struct ImageSetMatcherOptions {
  // The matcher, as for CreateMatcher (method, weights, keypoints, resize, ...).
  MatcherOptions matcher;
  // Reuse per-image results across pairs; false runs every pair from scratch
  // through the plain Matcher (the baseline of rcm_sfm_benchmark).
  bool reuse = true;
  // Images whose per-image results are kept (least recently used ones are
  // dropped); RCM-Lite at 1024×683 keeps about 130 MB per image. >= 1.
  int cache_images = 16;

  void Check() const;
};

struct ImageSetMatcherStats {
  int64_t pairs = 0;        // Match calls
  int64_t extractions = 0;  // per-image computations (cache misses)
  int64_t cache_hits = 0;
  int64_t zoomed = 0;  // pairs whose overlap zoom pass was kept (RCM)
};

class ImageSetMatcher {
 public:
  virtual ~ImageSetMatcher() = default;
  // Matches image i with image j of the set (indices into the paths given).
  // Throws rcm::Error on a bad index or an image that cannot be read.
  // RCM runs the overlap zoom (overlap_zoom.h; MatcherOptions::zoom_gap,
  // else the weights' setting) as the plain Matcher does: its first pass from
  // the cache, and for a pair that zooms both photos read again for the
  // zoom pass (not cached).
  virtual Matches Match(int i, int j) = 0;
  // RCM's semi-sparse form with image i's keypoints given (in its pixels)
  // instead of detected: image i is the source, every match's points0 is one
  // of `keypoints_i` (those outside the image dropped); no overlap zoom. Other methods have
  // no such form: throws rcm::Error naming the method.
  virtual Matches MatchWithSourceKeypoints(int i, int j, const std::vector<Point2f>& keypoints_i);
  // The image's own detected keypoints, in its pixels: for RCM the keypoints
  // it would take as the source of a pair (detector, NMS, top max_keypoints);
  // for the classical methods and ALIKE its features' positions.
  virtual std::vector<Point2f> Keypoints(int i) = 0;
  // The size of image i as read; its per-image work is done (and cached) by
  // this call if it was not yet, so that a caller may time it apart.
  virtual cv::Size Size(int i) = 0;
  virtual std::string Name() const = 0;
  const ImageSetMatcherStats& stats() const { return stats_; }

 protected:
  ImageSetMatcherStats stats_;
};

std::unique_ptr<ImageSetMatcher> CreateImageSetMatcher(const std::vector<std::string>& paths,
                                                       const ImageSetMatcherOptions& options);

// For the implementations: paths[i], or rcm::Error naming the bad index.
const std::string& ImagePath(const std::vector<std::string>& paths, int i);

// A least-recently-used cache of per-image values, for the implementations.
template <typename Value>
class ImageLru {
 public:
  explicit ImageLru(int capacity) : capacity_(capacity) {}
  // The cached value of image i (a cache hit in `stats`), or else the one
  // compute() returns, cached (an extraction in `stats`).
  template <typename Compute>
  Value& Get(int i, ImageSetMatcherStats& stats, Compute compute) {
    if (Value* v = Find(i)) {
      ++stats.cache_hits;
      return *v;
    }
    ++stats.extractions;
    return Insert(i, compute());
  }
  // The cached value of image i, or null (and then marks it most recent).
  Value* Find(int i) {
    for (auto it = order_.begin(); it != order_.end(); ++it) {
      if (it->first == i) {
        order_.splice(order_.begin(), order_, it);
        return &order_.front().second;
      }
    }
    return nullptr;
  }
  Value& Insert(int i, Value v) {
    order_.emplace_front(i, std::move(v));
    while (static_cast<int>(order_.size()) > capacity_) order_.pop_back();
    return order_.front().second;
  }
  int size() const { return static_cast<int>(order_.size()); }

 private:
  int capacity_;
  std::list<std::pair<int, Value>> order_;
};

// The skeleton of a set matcher whose per-image result is a set of features
// (SIFT/ORB/AKAZE, ALIKE): the cache of (features, size), the statistics and
// the reuse switch. An implementation says how one image file is read and
// described, where its features are, and how two feature sets are matched.
template <typename Features>
class FeatureSetMatcher : public ImageSetMatcher {
 public:
  FeatureSetMatcher(std::vector<std::string> paths, const ImageSetMatcherOptions& options)
      : paths_(std::move(paths)), options_(options), cache_(options.cache_images) {}

  Matches Match(int i, int j) override {
    ++stats_.pairs;
    if (!options_.reuse) {  // every pair from scratch: the baseline
      return MatchDescribed(Describe(At(i)).features, Describe(At(j)).features);
    }
    const Features a = Get(i).features;  // a copy: Get(j) may drop image i from a cache of 1
    return MatchDescribed(a, Get(j).features);
  }
  std::vector<Point2f> Keypoints(int i) override { return Positions(Get(i).features); }
  cv::Size Size(int i) override { return Get(i).size; }

 protected:
  struct Described {
    Features features;
    cv::Size size;  // the image's, as read
  };
  // Reads the image at `path` and describes it; throws rcm::Error naming it.
  virtual Described Describe(const std::string& path) = 0;
  virtual Matches MatchDescribed(const Features& a, const Features& b) = 0;
  virtual std::vector<Point2f> Positions(const Features& f) = 0;
  const ImageSetMatcherOptions& options() const { return options_; }

 private:
  const std::string& At(int i) const { return ImagePath(paths_, i); }
  const Described& Get(int i) {
    return cache_.Get(i, stats_, [&] { return Describe(At(i)); });
  }

  std::vector<std::string> paths_;
  ImageSetMatcherOptions options_;
  ImageLru<Described> cache_;
};

}  // namespace rcm
