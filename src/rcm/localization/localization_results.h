// What rcm localize writes and reads back (localizer.h): hloc's results file
// (NAME QW QX QY QZ TX TY TZ, world to camera, one line per localised query)
// and the run log's record of each query (RESULTS.log.jsonl: retrieved
// images, matches, correspondences, inliers, seconds by stage, the pose or
// why there is none), which --resume continues from and rcm eval localize
// reads for the times.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "rcm/sfm/colmap_model.h"

namespace rcm {

// One query of an rcm localize run: its pose or why there is none, and what
// led there.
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
  // Where those seconds went (the log's "stages"); what is left is reading
  // the query's photo and camera, and building the matcher and the
  // retrieval's index at the first query.
  struct Stages {
    // The retrieval's descriptor of the query (and of the map images at the
    // first query).
    double retrieval = 0;
    // The matcher's per-image work (RCM: the extractor) on the query and on
    // the retrieved map images not in its cache.
    double extraction = 0;
    // The per-pair part of the matching (RCM: switcher, attention,
    // assignment, fine stage, and the overlap zoom's passes).
    double matching = 0;
    // The query points aligned at full resolution (refine lk).
    double alignment = 0;
    // Undistortion, PnP's LO-RANSAC and the refinement on the map's cameras.
    double pose = 0;

    // Each stage's seconds added (two attempts, or the queries of a run).
    Stages& operator+=(const Stages& o) {
      retrieval += o.retrieval, extraction += o.extraction, matching += o.matching;
      alignment += o.alignment, pose += o.pose;
      return *this;
    }
    double Total() const { return retrieval + extraction + matching + alignment + pose; }
  } stages;
  // Matched again at the photos' own size after failing at match_long_side
  // (retry_full_size); first_failure says why the first attempt failed.
  bool retried_full_size = false;
  std::string first_failure;
  bool resumed = false;  // taken from the log of an earlier run
};

// hloc's results file: "NAME QW QX QY QZ TX TY TZ" per localised query.
struct LocalizedQuery {
  std::string name;
  CameraPose pose;
};
// Throws rcm::Error naming the file and line: a missing file, a line without
// 8 fields, a non-number, a zero quaternion, a repeated name.
std::vector<LocalizedQuery> ReadLocalizationResults(const std::filesystem::path& path);

// The run log's record of one query ("stages" holds Stages field by field).
nlohmann::json ToJson(const QueryLocalization& r);
// The record read back (resumed set); logs written before the stages
// (session 27) give their "pose_seconds" as the pose stage. Throws
// nlohmann's error on a record without the fields ToJson always writes.
QueryLocalization QueryLocalizationFromJson(const std::string& name, const nlohmann::json& j);

// The results file of the localised queries, written to PATH.part and moved
// over PATH, so that an interrupted run never leaves half a file. Throws
// rcm::Error when it cannot be written.
void WriteLocalizationResults(const std::filesystem::path& path,
                              const std::vector<QueryLocalization>& queries);

}  // namespace rcm
