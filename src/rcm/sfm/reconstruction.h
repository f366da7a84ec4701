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
// With known cameras (`--poses CAMERAS`, hloc's path for Aachen), step 5's
// mapper is replaced by `colmap point_triangulator` with the poses and
// intrinsics fixed: the model's points are in the cameras' frame and units.
// Method colmap-sift runs COLMAP's own SIFT extraction and matching (CPU)
// instead of 3–4, the baseline.
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <ostream>
#include <string>
#include <vector>

#include "rcm/matching/matcher.h"
#include "rcm/sfm/colmap_database.h"
#include "rcm/sfm/colmap_model.h"
#include "rcm/sfm/image_pairs.h"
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
  // principal point at the centre unless given), kept fixed by the mapper. Empty: the EXIF focal length
  // when an image has one (SIMPLE_RADIAL, prior trusted), else COLMAP's guess
  // 1.2 · long side (SIMPLE_RADIAL, refined by the mapper).
  std::string camera;
  // Known cameras: a cameras file (NAME W H FX FY CX CY QW QX QY QZ TX TY TZ,
  // as ../shared/data/sfm/*/cameras.txt) or a COLMAP text model with pinhole
  // cameras. Every image must be in it (by its name relative to `images`, or
  // its file name) at its size; each gets its own PINHOLE camera and its
  // pose, and only the points are triangulated. Empty: the mapper
  // reconstructs the cameras. Not with colmap-sift or `camera`.
  std::string poses;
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
  // Per-image computations of the matching (cache misses over all matchers):
  // one per image at best; more when a cache or the shards repeat work.
  int64_t extractions = 0;
  // Pairs whose overlap zoom pass was kept (RCM; ImageSetMatcherStats::zoomed).
  int64_t zoomed = 0;
  // The three merging modes side by side (not for colmap-sift).
  std::vector<TrackReport> track_reports;
  int64_t verified_matches = 0;  // inliers of COLMAP's verification
  int registered = 0;            // images in the model written
  int models = 0;                // models the mapper made
  std::filesystem::path model_dir;  // DIR/sparse
};

// Throws rcm::Error naming the problem: no readable images (or fewer than 2),
// a bad pairs spec or file, an output folder in use, a resume with other
// settings, COLMAP missing or failing, pairs that failed to match (their
// message; the others' matches are kept for --resume), or a mapper that
// registered nothing. RunSfm is PlanSfm, the plan's pairs matched in this
// process (MatchSfmShard, sfm_shards.h), and FinishSfm.
SfmResult RunSfm(const SfmOptions& options);

// rcm sfm in steps that any scheduler can drive (issue 19): PlanSfm here,
// the pairs still to match cut into shards and matched anywhere
// (sfm_shards.h), their files stored in OUTPUT, then FinishSfm here.
struct SfmPlan {
  // The options checked, with the method parsed into matcher.method and the
  // shipped weights filled in when none were given.
  SfmOptions options;
  // The images used (names relative to options.images, sorted), their paths
  // and sizes; the unreadable ones skipped, with the reason.
  std::vector<std::string> images;
  std::vector<std::string> paths;
  std::vector<cv::Size> sizes;
  std::vector<std::string> skipped;
  // With options.poses: each image's known camera, in the order of `images`.
  std::vector<GroundTruthCamera> known_cameras;
  // Every pair, in the database's order.
  std::vector<ImagePair> pairs;
  // The pairs (indices into `pairs`) with no complete match file in
  // OUTPUT/matches: all of them unless resuming. Empty for colmap-sift.
  std::vector<int> todo;
};

// Steps 1–2 of RunSfm: reads the images (skipping unreadable ones), selects
// the pairs, takes over the output folder (new, --resume or --overwrite, as
// RunSfm) and writes pairs.txt and image_list.txt there. Throws as RunSfm.
SfmPlan PlanSfm(const SfmOptions& options);

// How the plan's matching went, for FinishSfm's checks and report.
struct SfmMatchingReport {
  int pairs_matched = 0;            // matched by this run
  double seconds = 0;               // matching's wall time
  int64_t extractions = 0;          // per-image computations, over all matchers
  int64_t zoomed = 0;               // pairs whose overlap zoom pass was kept
  std::vector<std::string> errors;  // pairs that failed, one message each
};

// Steps 4–6 of RunSfm over the match files in OUTPUT/matches (all of the
// plan's pairs, read in the plan's order) and the keypoint files in
// OUTPUT/keypoints (an image without one has its keypoints computed here):
// tracks, the database, COLMAP's verification and mapper (colmap_stages.h,
// one function per stage). The database does
// not depend on where or in which order the pairs were matched. Throws
// rcm::Error when `matching` has errors (the first named, with their count),
// when a pair has no complete match file, or as RunSfm.
SfmResult FinishSfm(const SfmPlan& plan, const SfmMatchingReport& matching);

}  // namespace rcm
