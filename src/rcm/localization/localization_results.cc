#include "rcm/localization/localization_results.h"

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <set>
#include <sstream>

#include "rcm/util/check.h"

namespace rcm {

namespace fs = std::filesystem;
using Json = nlohmann::json;

namespace {

Json PoseJson(const CameraPose& pose) {
  const auto q = RotationToQuaternion(pose.R);
  return {{"qvec", {q[0], q[1], q[2], q[3]}}, {"tvec", {pose.t[0], pose.t[1], pose.t[2]}}};
}

CameraPose PoseFromJson(const Json& j) {
  CameraPose p;
  const auto& q = j.at("qvec");
  p.R = QuaternionToRotation(q.at(0), q.at(1), q.at(2), q.at(3));
  for (int i = 0; i < 3; ++i) p.t[i] = j.at("tvec").at(i);
  return p;
}

}  // namespace

Json ToJson(const QueryLocalization& r) {
  Json j = {{"localized", r.localized},
            {"retrieved", r.retrieved},
            {"matches", r.matches},
            {"correspondences", r.correspondences},
            {"refined", r.refined},
            {"inliers", r.inliers},
            {"seconds", r.seconds}};
  if (r.refinement_views > 0) {
    j["refinement"] = {{"views", r.refinement_views}, {"pairs", r.refinement_pairs}};
  }
  if (r.zoomed > 0) j["zoomed"] = r.zoomed;
  if (r.retried_full_size) {
    j["retried_full_size"] = true;
    j["first_failure"] = r.first_failure;
  }
  j["stages"] = {{"retrieval", r.stages.retrieval},
                 {"extraction", r.stages.extraction},
                 {"matching", r.stages.matching},
                 {"alignment", r.stages.alignment},
                 {"pose", r.stages.pose}};
  if (r.localized) {
    j.update(PoseJson(r.pose));
  } else {
    j["failure"] = r.failure;
  }
  return j;
}

QueryLocalization QueryLocalizationFromJson(const std::string& name, const Json& j) {
  QueryLocalization r;
  r.name = name;
  r.localized = j.at("localized");
  r.retrieved = j.at("retrieved").get<std::vector<std::string>>();
  r.matches = j.at("matches");
  r.correspondences = j.at("correspondences");
  r.refined = j.value("refined", int64_t{0});
  r.zoomed = j.value("zoomed", 0);
  r.retried_full_size = j.value("retried_full_size", false);
  r.first_failure = j.value("first_failure", std::string());
  if (j.contains("stages")) {
    const Json& s = j["stages"];
    r.stages.retrieval = s.value("retrieval", 0.0);
    r.stages.extraction = s.value("extraction", 0.0);
    r.stages.matching = s.value("matching", 0.0);
    r.stages.alignment = s.value("alignment", 0.0);
    r.stages.pose = s.value("pose", 0.0);
  } else {
    r.stages.pose = j.value("pose_seconds", 0.0);  // logs before the stages (session 27)
  }
  r.inliers = j.at("inliers");
  r.seconds = j.at("seconds");
  if (j.contains("refinement")) {
    r.refinement_views = j["refinement"].at("views");
    r.refinement_pairs = j["refinement"].at("pairs");
  }
  if (r.localized) {
    r.pose = PoseFromJson(j);
  } else {
    r.failure = j.value("failure", std::string());
  }
  r.resumed = true;
  return r;
}

void WriteLocalizationResults(const fs::path& path,
                              const std::vector<QueryLocalization>& queries) {
  const fs::path tmp = path.string() + ".part";
  {
    std::ofstream out(tmp);
    RCM_CHECK(out.good(), "cannot write ", tmp.string());
    out.precision(17);
    for (const auto& q : queries) {
      if (!q.localized) continue;
      const auto r = RotationToQuaternion(q.pose.R);
      out << q.name << " " << r[0] << " " << r[1] << " " << r[2] << " " << r[3] << " "
          << q.pose.t[0] << " " << q.pose.t[1] << " " << q.pose.t[2] << "\n";
    }
    RCM_CHECK(out.good(), "cannot write ", tmp.string());
  }
  fs::rename(tmp, path);
}

std::vector<LocalizedQuery> ReadLocalizationResults(const fs::path& path) {
  std::error_code ec;
  RCM_CHECK(fs::is_regular_file(path, ec), "results file ", path.string(), " does not exist");
  std::vector<LocalizedQuery> results;
  std::set<std::string> names;
  for (const auto& [number, line] : ReadDataLines(path, /*inline_comments=*/true)) {
    std::istringstream words(line);
    std::vector<std::string> f;
    for (std::string w; words >> w;) f.push_back(w);
    if (f.empty()) continue;
    RCM_CHECK(f.size() == 8, "results file ", path.string(), " line ", number,
              ": expected NAME QW QX QY QZ TX TY TZ, got ", f.size(), " fields");
    double v[7];
    for (int i = 0; i < 7; ++i) {
      char* end = nullptr;
      v[i] = std::strtod(f[i + 1].c_str(), &end);
      RCM_CHECK(end != f[i + 1].c_str() && *end == 0 && std::isfinite(v[i]), "results file ",
                path.string(), " line ", number, ": '", f[i + 1], "' is not a finite number");
    }
    LocalizedQuery q;
    q.name = f[0];
    try {
      q.pose.R = QuaternionToRotation(v[0], v[1], v[2], v[3]);
    } catch (const Error&) {
      RCM_THROW("results file ", path.string(), " line ", number, ": zero quaternion");
    }
    q.pose.t = {v[4], v[5], v[6]};
    RCM_CHECK(names.insert(q.name).second, "results file ", path.string(), " line ", number,
              ": query ", q.name, " is listed twice");
    results.push_back(std::move(q));
  }
  return results;
}

}  // namespace rcm
