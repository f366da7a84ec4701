// `rcm eval localize RESULTS GROUND_TRUTH`: localised queries against
// ground-truth cameras, with hloc's / the Long-Term Visual Localization
// benchmark's figure: the share of queries whose position and rotation are
// both within each (metres, degrees) threshold. A query that failed counts
// as not localised. For a map reconstructed without known poses, the map's
// own cameras are first aligned to the ground truth by a similarity fitted to
// their whole poses (FitSimilarityFromPoses, sfm_evaluation.h: centres alone
// leave the rotation about a line of cameras free) and the queries' poses
// brought into that frame.
#pragma once

#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

namespace rcm {

struct LocalizationEvaluationOptions {
  // The map's model (an rcm sfm output or a model folder) to align by; empty:
  // the results are in the ground truth's frame already (a map built from
  // the known poses).
  std::string map;
  // The queries: empty takes them from RESULTS.log.jsonl when it exists (so
  // that failed queries count), else the results' names.
  std::vector<std::string> queries;
  // (metres, degrees): Aachen's three, then three for small scenes.
  std::vector<std::pair<double, double>> thresholds = {{0.25, 2}, {0.5, 5}, {1, 10},
                                                       {0.01, 1}, {0.05, 2}, {0.1, 5}};
};

struct LocalizationEvaluation {
  int queries = 0, localized = 0, failed = 0;
  std::vector<std::pair<double, double>> thresholds;
  std::vector<double> recall;  // per threshold, in [0, 1]
  // Medians over every query (a failed one counts as infinitely wrong).
  double position_error_median_m = 0, rotation_error_median_deg = 0;
  bool aligned = false;
  int alignment_cameras = 0, alignment_inliers = 0;
  struct Query {
    std::string name;
    bool localized = false;
    double position_error_m = 0, rotation_error_deg = 0;  // infinite when not localised
  };
  std::vector<Query> per_query;
};

// Throws rcm::Error naming the file: unreadable results or ground truth, a
// query without ground truth, a map with fewer than 3 cameras in the ground
// truth to align by.
LocalizationEvaluation EvaluateLocalization(const std::filesystem::path& results,
                                            const std::filesystem::path& ground_truth,
                                            const LocalizationEvaluationOptions& options = {});

nlohmann::ordered_json ToJson(const LocalizationEvaluation& e);
// One table row per evaluation ("method | queries | recall... | medians").
std::string LocalizationTable(const std::vector<std::pair<std::string, LocalizationEvaluation>>& rows);

}  // namespace rcm
