// `rcm sfm IMAGES --output DIR`: photos to a COLMAP reconstruction (issue 10).
//   1. images: every photo under IMAGES (sorted); unreadable ones are skipped
//      and reported;
//   2. pairs: exhaustive, sequential:K or a pairs file (image_pairs.h);
//   3. matching through an ImageSetMatcher (per-image work once, LRU), each
//      pair's raw matches kept in DIR/matches/ as it completes, so an
//      interrupted run (--resume) continues where it stopped;
//   4. tracks: per-image keypoints shared across pairs (tracks.h);
//   5. a COLMAP 3.8 database (DIR/database.db), COLMAP's geometric
//      verification (matches_importer over the pairs) and `colmap mapper`;
//   6. the largest model in COLMAP's text format in DIR/sparse/.
// Method colmap-sift runs COLMAP's own SIFT extraction and matching (CPU)
// instead of 3–4, the baseline.
#pragma once

#include <filesystem>
#include <ostream>
#include <string>
#include <vector>

#include "rcm/matching/matcher.h"
#include "rcm/sfm/colmap_database.h"
#include "rcm/sfm/tracks.h"

namespace rcm {

struct SfmOptions {
  // The photo folder (searched recursively) and the output folder.
  std::string images;
  std::string output;
  // rcm, rcm-lite, sift, orb, akaze (through rcm's matchers), or colmap-sift.
  std::string method = "rcm";
  // Matcher settings (method and weights as for rcm match; weights empty:
  // the shipped model).
  MatcherOptions matcher;
  // exhaustive, sequential:K, or a pairs file.
  std::string pairs = "exhaustive";
  TrackOptions tracks;
  // One camera shared by all images (they must have one size) or one per image.
  bool single_camera = true;
  // Intrinsics when given: "f", "fx,fy" or "fx,fy,cx,cy" in pixels (PINHOLE,
  // principal point at the centre unless given). Empty: the EXIF focal length
  // when an image has one (SIMPLE_RADIAL, prior trusted), else COLMAP's guess
  // 1.2 · long side (SIMPLE_RADIAL, refined by the mapper).
  std::string camera;
  // Images whose per-image results the matcher keeps.
  int cache_images = 16;
  // An output folder holding something is refused unless one of these:
  // resume keeps DIR/matches/ of an earlier run with the same settings and
  // matches only the pairs missing; overwrite deletes what rcm sfm wrote there.
  bool resume = false;
  bool overwrite = false;
  // The COLMAP executable.
  std::string colmap = "colmap";
  // Threads for COLMAP (0: its default) .
  int threads = 0;
  // Progress and reports (null: silent).
  std::ostream* progress = nullptr;

  void Check() const;
};

// Track statistics of one merging mode.
struct TrackReport {
  TrackMerging merging = TrackMerging::kNone;
  int64_t raw_matches = 0, kept_matches = 0, tracks = 0;
  double track_length_mean = 0;
};

struct SfmResult {
  std::vector<std::string> images;   // used, names relative to the folder
  std::vector<std::string> skipped;  // unreadable, with the reason
  int pairs = 0, pairs_matched = 0, pairs_resumed = 0;
  double matching_seconds = 0;
  // The three merging modes side by side (not for colmap-sift).
  std::vector<TrackReport> track_reports;
  int64_t verified_matches = 0;  // inliers of COLMAP's verification
  int registered = 0;            // images in the model written
  int models = 0;                // models the mapper made
  std::filesystem::path model_dir;  // DIR/sparse
};

// Throws rcm::Error naming the problem: no readable images (or fewer than 2),
// a bad pairs spec or file, an output folder in use, a resume with other
// settings, COLMAP missing or failing, or a mapper that registered nothing.
SfmResult RunSfm(const SfmOptions& options);

}  // namespace rcm
