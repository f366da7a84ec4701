// What `rcm eval` shows: one table row per method on stdout, a JSON summary,
// and plots (MMA curves, homography accuracy, pose-error CDFs).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "rcm/eval/homography_benchmark.h"
#include "rcm/eval/pose_benchmark.h"

namespace rcm {

// One method's per-pair results on a benchmark.
struct HomographyRow {
  std::string method;
  std::vector<HomographyPairResult> results;
};
struct PoseRow {
  std::string method;
  std::vector<PosePairResult> results;
};

// The subsets present in the rows: kAll, then kIllumination / kViewpoint
// when some sequence is named i_* / v_*.
std::vector<HomographySubset> PresentSubsets(const std::vector<HomographyRow>& rows);

// A fixed-width table, one row per method (and per subset when present):
// method, pairs, failed, acc@1/3/5, MMA@1/3/5/10, matches, s/pair.
std::string HomographyTable(const std::vector<HomographyRow>& rows);
// method, pairs, failed, AUC@5/10/20 (%), precision (%), matches, s/pair.
std::string PoseTable(const std::vector<PoseRow>& rows);

// One summary as JSON: pairs, failed, acc@1, acc@3, acc@5, mma@1 ... mma@10,
// matches, seconds_per_pair (fractions in [0, 1] for acc and mma).
nlohmann::ordered_json ToJson(const HomographySummary& s);
// pairs, failed, auc@5, auc@10, auc@20, precision (percent), matches,
// seconds_per_pair.
nlohmann::ordered_json ToJson(const PoseSummary& s);
// And back (what rcm eval pose --json wrote for one method). Throws rcm::Error
// naming the first missing or mistyped field.
PoseSummary PoseSummaryFromJson(const nlohmann::ordered_json& j);

// {method: summary, ...}; homography summaries get "illumination" and
// "viewpoint" objects when those subsets are present.
nlohmann::ordered_json HomographyJson(const std::vector<HomographyRow>& rows);
nlohmann::ordered_json PoseJson(const std::vector<PoseRow>& rows);

// MMA against threshold (1..10 px) for every method; one panel per present
// subset (overall, illumination, viewpoint), as in D2-Net's figure.
cv::Mat PlotMma(const std::vector<HomographyRow>& rows);
// Share of pairs with mean corner error below t, t in [0, 10] px.
cv::Mat PlotHomographyAccuracy(const std::vector<HomographyRow>& rows);
// Cumulative distribution of the pose error (max of rotation and
// translation angle), 0..30 degrees; failed pairs never reach it.
cv::Mat PlotPoseErrorCdf(const std::vector<PoseRow>& rows);

// Writes `json` (pretty) to path. Throws rcm::Error naming the path when the
// folder does not exist or writing fails.
void WriteJsonFile(const std::filesystem::path& path, const nlohmann::ordered_json& json);

}  // namespace rcm
