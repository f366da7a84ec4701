// Per-image keypoints shared across pairs, so that matches chain into tracks
// (rcm sfm, issue 10 item 3). RCM's matches are semi-sparse: the source
// image's points are its detected keypoints, exactly, but the target's are a
// grid cell plus a sub-pixel offset, and which image is the source changes
// from pair to pair. So one scene point lands at slightly different target
// positions in different pairs, and its track breaks. Three ways to assign a
// keypoint index to a point of image i:
//   none      a point that is exactly one of image i's detected keypoints is
//             that keypoint; any other point is a new keypoint of its own;
//   quantize  ... any other point joins the nearest earlier non-detected point
//             of image i within merge_radius (from any pair), else is new
//             (hloc's quantisation for dense matchers, without the grid);
//   snap      ... any other point first snaps to the nearest detected
//             keypoint of image i within snap_radius (the detector runs on
//             both images anyway), else is quantised as above.
// Classical matchers' points are all detected keypoints, so every mode gives
// the same tracks for them.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "rcm/matching/matches.h"
#include "rcm/sfm/image_pairs.h"

namespace rcm {

enum class TrackMerging { kNone, kQuantize, kSnap };
TrackMerging ParseTrackMerging(const std::string& name);  // "none", "quantize", "snap"
std::string TrackMergingName(TrackMerging merging);

struct TrackOptions {
  TrackMerging merging = TrackMerging::kSnap;
  // Snapping radius in pixels (RCM's fine stage refines to about 1 px).
  double snap_radius = 2.0;
  // Quantisation radius in pixels.
  double merge_radius = 1.5;

  void Check() const;
};

// One pair's raw matches, in pixels of the images.
struct PairMatches {
  ImagePair pair;
  Matches matches;
};

struct TrackGraph {
  // Keypoints per image: its detected keypoints first (in their order), then
  // the points added by the merging rule.
  std::vector<std::vector<Point2f>> keypoints;
  // Per pair (same order as the input): keypoint index pairs, one-to-one
  // within the pair (of several matches on one keypoint the most confident is
  // kept, as COLMAP's two-view geometry expects).
  std::vector<std::vector<std::array<uint32_t, 2>>> matches;
  // Per pair, the confidence of each kept match (aligned with `matches`).
  std::vector<std::vector<float>> confidence;
  int64_t raw_matches = 0;   // matches given
  int64_t kept_matches = 0;  // matches left after the one-to-one rule
  // Tracks: connected components of the match graph over (image, keypoint)
  // that reach two or more images; mean number of images per track.
  int64_t tracks = 0;
  double track_length_mean = 0.0;

  double kept_share() const {
    return raw_matches > 0 ? static_cast<double>(kept_matches) / raw_matches : 0.0;
  }
};

// `detected[i]`: image i's own detected keypoints (ImageSetMatcher::Keypoints).
// Throws rcm::Error on a pair index outside [0, detected.size()).
TrackGraph BuildTracks(const std::vector<std::vector<Point2f>>& detected,
                       const std::vector<PairMatches>& pairs, const TrackOptions& options);

}  // namespace rcm
