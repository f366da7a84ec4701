#include "rcm/localization/localization_evaluation.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>

#include <opencv2/core.hpp>

#include "rcm/geometry/pose_error.h"
#include "rcm/localization/localization_results.h"
#include "rcm/sfm/colmap_model.h"
#include "rcm/sfm/sfm_evaluation.h"
#include "rcm/util/check.h"

namespace rcm {

namespace fs = std::filesystem;

namespace {

// The query names of RESULTS.log.jsonl, in order, or empty when it is absent.
std::vector<std::string> LoggedQueries(const fs::path& results) {
  std::vector<std::string> names;
  std::ifstream in(results.string() + ".log.jsonl");
  for (std::string line; std::getline(in, line);) {
    try {
      const auto j = nlohmann::json::parse(line);
      const std::string name = j.at("pair");
      if (std::find(names.begin(), names.end(), name) == names.end()) names.push_back(name);
    } catch (const std::exception&) {
      // A line cut by an interrupt: the run's own resume skips it too.
    }
  }
  return names;
}

}  // namespace

LocalizationEvaluation EvaluateLocalization(const fs::path& results_path,
                                            const fs::path& ground_truth,
                                            const LocalizationEvaluationOptions& o) {
  const std::vector<LocalizedQuery> results = ReadLocalizationResults(results_path);
  const std::vector<GroundTruthCamera> gt = ReadKnownCameras(ground_truth);
  std::map<std::string, const GroundTruthCamera*> gt_by_name;
  for (const auto& g : gt) gt_by_name[g.name] = &g;
  std::map<std::string, const LocalizedQuery*> result_by_name;
  for (const auto& r : results) result_by_name[r.name] = &r;

  std::vector<std::string> names = o.queries;
  if (names.empty()) names = LoggedQueries(results_path);
  if (names.empty()) {
    for (const auto& r : results) names.push_back(r.name);
  }
  RCM_CHECK(!names.empty(), "results file ", results_path.string(),
            " localises no query and has no log naming the queries");

  LocalizationEvaluation e;
  e.thresholds = o.thresholds;
  // The similarity from the results' frame to the ground truth's.
  Similarity align;
  if (!o.map.empty()) {
    // Only the map's poses: its cameras may have any model (rcm sfm's own
    // reconstructions are SIMPLE_RADIAL unless --camera fixed them).
    std::error_code ec;
    RCM_CHECK(fs::is_directory(o.map, ec), "map ", o.map,
              " is not a folder (an rcm sfm output or a COLMAP text model)");
    std::vector<CameraPose> src, dst;
    for (const ColmapImage& m : ReadColmapTextModel(ColmapModelFolder(o.map)).images) {
      const auto it = gt_by_name.find(m.name);
      if (it == gt_by_name.end()) continue;
      src.push_back(m.pose);
      dst.push_back(it->second->pose);
    }
    e.alignment_cameras = static_cast<int>(src.size());
    RCM_CHECK(src.size() >= 3, "map ", o.map, ": ", src.size(), " of its cameras are in ",
              ground_truth.string(), "; aligning it needs 3");
    const RobustSimilarity r = FitSimilarityFromPoses(src, dst);
    align = r.transform;
    e.alignment_inliers = static_cast<int>(std::count(r.inliers.begin(), r.inliers.end(), true));
    e.aligned = true;
  }
  const cv::Matx33d Ra = ToMatx(align.R);
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> pos, rot;
  for (const std::string& name : names) {
    const auto g = gt_by_name.find(name);
    RCM_CHECK(g != gt_by_name.end(), "query ", name, " has no camera in ", ground_truth.string());
    LocalizationEvaluation::Query q;
    q.name = name;
    q.position_error_m = q.rotation_error_deg = inf;
    const auto r = result_by_name.find(name);
    if (r != result_by_name.end()) {
      q.localized = true;
      q.position_error_m =
          Distance(align.Apply(r->second->pose.Centre()), g->second->pose.Centre());
      // World-to-camera rotation in the ground truth's frame: R·Raᵀ.
      q.rotation_error_deg = RotationError(ToMatx(g->second->pose.R), ToMatx(r->second->pose.R) * Ra.t());
    }
    e.localized += q.localized;
    pos.push_back(q.position_error_m);
    rot.push_back(q.rotation_error_deg);
    e.per_query.push_back(q);
  }
  e.queries = static_cast<int>(names.size());
  e.failed = e.queries - e.localized;
  for (const auto& [m, deg] : e.thresholds) {
    int ok = 0;
    for (const auto& q : e.per_query) ok += q.position_error_m <= m && q.rotation_error_deg <= deg;
    e.recall.push_back(static_cast<double>(ok) / e.queries);
  }
  e.position_error_median_m = MedianOrInfinity(pos);
  e.rotation_error_median_deg = MedianOrInfinity(rot);
  return e;
}

nlohmann::ordered_json ToJson(const LocalizationEvaluation& e) {
  auto finite = [](double v) -> nlohmann::ordered_json {
    return std::isfinite(v) ? nlohmann::ordered_json(v) : nlohmann::ordered_json(nullptr);
  };
  nlohmann::ordered_json j;
  j["queries"] = e.queries;
  j["localized"] = e.localized;
  j["failed"] = e.failed;
  nlohmann::ordered_json recall = nlohmann::ordered_json::array();
  for (size_t i = 0; i < e.thresholds.size(); ++i) {
    recall.push_back({{"metres", e.thresholds[i].first},
                      {"degrees", e.thresholds[i].second},
                      {"recall", e.recall[i]}});
  }
  j["recall"] = recall;
  j["position_error_median_m"] = finite(e.position_error_median_m);
  j["rotation_error_median_deg"] = finite(e.rotation_error_median_deg);
  j["aligned"] = e.aligned;
  if (e.aligned) {
    j["alignment_cameras"] = e.alignment_cameras;
    j["alignment_inliers"] = e.alignment_inliers;
  }
  nlohmann::ordered_json per = nlohmann::ordered_json::array();
  for (const auto& q : e.per_query) {
    per.push_back({{"name", q.name},
                   {"localized", q.localized},
                   {"position_error_m", finite(q.position_error_m)},
                   {"rotation_error_deg", finite(q.rotation_error_deg)}});
  }
  j["queries_detail"] = per;
  return j;
}

std::string LocalizationTable(
    const std::vector<std::pair<std::string, LocalizationEvaluation>>& rows) {
  std::ostringstream out;
  if (rows.empty()) return "";
  const auto& th = rows[0].second.thresholds;
  out << "| method | localised |";
  for (const auto& [m, d] : th) {
    std::ostringstream h;
    h << (m < 1 ? m * 100 : m) << (m < 1 ? " cm" : " m") << ", " << d << "°";
    out << " " << h.str() << " |";
  }
  out << " median position | median rotation |\n|---|---|";
  for (size_t i = 0; i < th.size(); ++i) out << "---|";
  out << "---|---|\n";
  char buf[64];
  for (const auto& [label, e] : rows) {
    out << "| " << label << " | " << e.localized << " / " << e.queries << " |";
    for (double r : e.recall) {
      std::snprintf(buf, sizeof(buf), " %.1f |", 100 * r);
      out << buf;
    }
    if (std::isfinite(e.position_error_median_m)) {
      std::snprintf(buf, sizeof(buf), " %.3f m | %.2f° |", e.position_error_median_m,
                    e.rotation_error_median_deg);
      out << buf << "\n";
    } else {
      out << " - | - |\n";
    }
  }
  return out.str();
}

}  // namespace rcm
