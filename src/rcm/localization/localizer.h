// `rcm localize MAP --map-images DIR --queries Q --output RESULTS`: new
// photos located in a map (issue 32, the paper's fourth benchmark through
// hloc's protocol).
//   1. the map: a COLMAP model with 3-D points (rcm sfm, from its own
//      reconstruction or from known poses) and its photos;
//   2. per query, the map images to match: a pairs file (hloc's, "query
//      map-image" per line) or the `retrieval` most similar (retrieval.h);
//   3. each pair matched by any rcm matcher (map image first, the query
//      second; per-image work cached across queries), and each match whose
//      map-side point lies within `snap_radius` of a triangulated keypoint
//      takes that keypoint's 3-D point: the 2D–3D correspondences;
//   4. the pose by P3P in LO-RANSAC (geometry/absolute_pose.h), intrinsics
//      fixed, the query's pixels undistorted first;
//   5. for a map of given poses, that pose refined on its inliers and on
//      the map images' cameras, every match an epipolar constraint
//      (geometry/pose_refinement.h).
// RESULTS is hloc's results file (NAME QW QX QY QZ TX TY TZ, world to
// camera); RESULTS.log.jsonl holds one record per query (retrieved images,
// matches, correspondences, inliers, time, or the reason it failed) and is
// what --resume continues from (both: localization_results.h). A query that fails (unreadable, no
// intrinsics, too few inliers) fails alone. Steps 2-5 for one query are
// query_localizer.h's; this runs them over the queries.
#pragma once

#include <filesystem>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "rcm/geometry/absolute_pose.h"
#include "rcm/geometry/pose_refinement.h"
#include "rcm/localization/localization_results.h"
#include "rcm/localization/retrieval.h"
#include "rcm/matching/match_refinement.h"
#include "rcm/matching/matcher.h"
#include "rcm/sfm/colmap_model.h"

namespace rcm {

// RCM's matching size in rcm localize (LocalizeOptions::match_long_side):
// per query at most `retrieval` RCM pairs, whose attention grows with the
// square of the target's cells; at 640 px a pair costs about a fifth of one
// at 1024 px.
inline constexpr int kRcmLocalizeLongSide = 640;

struct LocalizeOptions {
  // The map: an rcm sfm output folder or a folder holding a COLMAP text model.
  std::string map;
  // The folder the map's image names are relative to (rcm sfm's IMAGES).
  // Empty: the folder an rcm sfm map recorded (sfm/image_folder.h).
  std::string map_images;
  // A folder of query photos (searched recursively), or hloc's query list
  // (query_list.h) whose names are relative to query_images.
  std::string queries;
  std::string query_images;
  // Intrinsics of queries without a list: "f", "fx,fy" or "fx,fy,cx,cy" px.
  // Empty: each photo's EXIF focal length; a photo without is not localised.
  std::string camera;
  // hloc's pairs file ("query map-image" per line); empty: retrieval.
  std::string pairs;
  // Map images left out by name (RemoveMapImages: not matched, their
  // keypoints take no match; the 3-D points stay): rcm adapt localises its
  // held-aside images in the map of the others (adapt/adapt.h).
  std::vector<std::string> exclude_map_images;
  // Without pairs: match the K map images most similar to the query (0: all).
  // Each is an RCM pair (1.0-1.5 s at 640 px on this project's 2 cores):
  // three keep a query within the 8 s (with the full-size retries);
  // five were a little more accurate on entry-P10's reconstructed map and on
  // lund (docs/localization.md).
  int retrieval = 3;
  // The retrieval's global descriptor (retrieval.h): VLAD of RootSIFT by
  // default, or tiny images.
  RetrievalOptions retrieval_options;
  // rcm, rcm-lite, sift, orb, akaze, alike-n, alike-l.
  std::string method = "rcm";
  // The matcher's settings (weights empty: the shipped model). Its
  // resize_long_side is set from match_long_side and must be left 0.
  MatcherOptions matcher;
  // The long side (px) the photos are matched at; 0: their own size. Unset:
  // kRcmLocalizeLongSide for rcm and rcm-lite, their own size for the others.
  // RCM's query points are aligned at the photos' own size afterwards
  // (refine), which gives back what the smaller size loses
  // (docs/localization.md).
  std::optional<int> match_long_side;
  // A query whose pose fails at a match_long_side smaller than its photos is
  // matched again at their own size (a second matcher and cache): on
  // entry-P10 the widest-baseline query is lost at 640 px and found at full
  // size (docs/localization.md). Its time counts both attempts.
  bool retry_full_size = true;
  // The retry matches only the first this many of the query's map images (in
  // the retrieval's or the pairs file's order): at full size a pair costs
  // about four at 640 px, and on entry-P10 the three nearest found the same
  // pose as all five.
  int retry_images = 3;
  // How matches become 2D-3D correspondences:
  //   keypoints  RCM's semi-sparse form: the map image is the source with its
  //              triangulated keypoints as the source keypoints, the query
  //              the dense target, so every match lands on a 3-D point
  //              (no overlap zoom: the source keypoints are given);
  //   snap       match as usual (RCM with the weights' overlap zoom, as
  //              rcm match); a match's map-side point takes the 3-D point
  //              of the nearest triangulated keypoint within snap_radius.
  // snap is the default: on entry-P10 (docs/localization.md) keypoints gave
  // RCM as many inliers and no better poses (its map keypoints are matched
  // points, often not detector maxima, whose descriptors match less well).
  std::string correspondences = "snap";
  double snap_radius = 3.0;
  // Each correspondence's query point aligned at the photos' own resolution
  // to the map keypoint that holds its 3-D point (matching/match_refinement.h):
  // "lk" (Lucas-Kanade), "none", or "auto": lk for rcm and rcm-lite (their
  // query points are fine-stage estimates; entry-P10, docs/localization.md:
  // RCM's median 4.4 -> 2.7 cm), none for the detectors (SIFT 1.1 -> 1.4 cm).
  std::string refine = "auto";
  MatchRefinementOptions refinement;
  // The pose solver.
  AbsolutePoseOptions pose;
  // After PnP: "views", the pose refined on PnP's inliers and on the map
  // images' own cameras (geometry/pose_refinement.h) through 2D-2D pairs (a
  // map point, its query point as refined above) that must lie on their
  // epipolar lines; "none", PnP's pose; or "auto": views when the map's
  // poses were given (an rcm sfm --poses output), none when they were
  // estimated with its points. entry-P10 leave-one-out at 640 px
  // (docs/localization.md), the median position error: known poses, RCM
  // 3.3 -> 1.4 cm, SIFT 1.1 -> 0.7; reconstructed maps, RCM 6.0 -> 4.3, SIFT
  // 6.3 -> 7.3. PnP's pose is kept when no map image has enough pairs near
  // their lines.
  std::string pose_refinement = "auto";
  KnownViewRefinementOptions view_refinement;
  // Its 2D-2D pairs: "matches", every match with each map image, or
  // "correspondences", only those that took a 3-D point (RCM 2.4 cm, SIFT
  // 0.8 with known poses: most of RCM's matches land on no map point).
  std::string view_pairs = "matches";
  // Per-image matcher results kept (map images and the query).
  int cache_images = 16;
  // hloc's results file; its log goes beside it (RESULTS.log.jsonl).
  std::string output;
  // Continue a run whose log is there (queries logged are kept), or replace
  // its files; without either, existing files are refused.
  bool resume = false;
  bool overwrite = false;
  // Progress and warnings (null: silent).
  std::ostream* progress = nullptr;

  // Throws rcm::Error naming the first bad field.
  void Check() const;
};

struct LocalizeResult {
  std::vector<QueryLocalization> queries;  // in the order of the queries
  int localized = 0;
  int map_images = 0;
  int64_t map_points = 0;
  std::filesystem::path log;  // RESULTS.log.jsonl
};

// Throws rcm::Error, before writing anything, on bad options, a map without
// a model or 3-D points, a map image missing, no queries, a bad query list or
// pairs file (naming the line), a pairs file naming a map image the map lacks
// or a query not among the queries, or output files in the way.
LocalizeResult Localize(const LocalizeOptions& options);

}  // namespace rcm
