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
// what --resume continues from. A query that fails (unreadable, no
// intrinsics, too few inliers) fails alone.
#pragma once

#include <filesystem>
#include <ostream>
#include <string>
#include <vector>

#include "rcm/geometry/absolute_pose.h"
#include "rcm/geometry/pose_refinement.h"
#include "rcm/localization/retrieval.h"
#include "rcm/matching/match_refinement.h"
#include "rcm/matching/matcher.h"
#include "rcm/sfm/colmap_model.h"

namespace rcm {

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
  // Without pairs: match the K map images most similar to the query (0: all).
  int retrieval = 20;
  // The retrieval's global descriptor (retrieval.h): VLAD of RootSIFT by
  // default, or tiny images.
  RetrievalOptions retrieval_options;
  // rcm, rcm-lite, sift, orb, akaze, alike-n, alike-l.
  std::string method = "rcm";
  // The matcher's settings (weights empty: the shipped model).
  MatcherOptions matcher;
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

struct QueryLocalization {
  std::string name;
  bool localized = false;
  std::string failure;  // why not, when !localized
  CameraPose pose;      // world to camera, when localized
  std::vector<std::string> retrieved;
  int64_t matches = 0, correspondences = 0, refined = 0;
  int inliers = 0;
  // With pose_refinement "views": the map images and 2D-2D pairs the
  // refinement used (0 when it kept PnP's pose).
  int refinement_views = 0, refinement_pairs = 0;
  // Retrieved map images whose match with the query kept the overlap zoom's pass.
  int zoomed = 0;
  double seconds = 0;
  // Of those, the pose's: undistortion, PnP's LO-RANSAC and the refinement
  // on the map's cameras (the rest is retrieval, matching and the alignment).
  double pose_seconds = 0;
  bool resumed = false;  // taken from the log of an earlier run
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

// hloc's results file: "NAME QW QX QY QZ TX TY TZ" per localised query.
struct LocalizedQuery {
  std::string name;
  CameraPose pose;
};
// Throws rcm::Error naming the file and line: a missing file, a line without
// 8 fields, a non-number, a zero quaternion, a repeated name.
std::vector<LocalizedQuery> ReadLocalizationResults(const std::filesystem::path& path);

}  // namespace rcm
