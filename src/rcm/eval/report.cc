#include "rcm/eval/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>

#include "rcm/eval/plot.h"
#include "rcm/util/check.h"

namespace rcm {
namespace {

std::string Format(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), format, v);
  return buf;
}

// Left-aligned first column, right-aligned others.
std::string RenderTable(const std::vector<std::vector<std::string>>& cells) {
  std::vector<std::size_t> widths;
  for (const auto& row : cells) {
    widths.resize(std::max(widths.size(), row.size()), 0);
    for (std::size_t c = 0; c < row.size(); ++c) widths[c] = std::max(widths[c], row[c].size());
  }
  std::string out;
  for (std::size_t r = 0; r < cells.size(); ++r) {
    std::string line;
    for (std::size_t c = 0; c < cells[r].size(); ++c) {
      const std::string& s = cells[r][c];
      const std::string pad(widths[c] - s.size(), ' ');
      line += c == 0 ? s + pad : "  " + pad + s;
    }
    out += line + "\n";
    if (r == 0) {
      std::size_t total = 0;
      for (std::size_t c = 0; c < widths.size(); ++c) total += widths[c] + (c ? 2 : 0);
      out += std::string(total, '-') + "\n";
    }
  }
  return out;
}

std::string SubsetSuffix(HomographySubset subset) {
  switch (subset) {
    case HomographySubset::kIllumination:
      return " (illum.)";
    case HomographySubset::kViewpoint:
      return " (viewp.)";
    case HomographySubset::kAll:
      break;
  }
  return "";
}

// The empirical CDF of `errors` as a step curve on [0, x_max]: the share of
// all errors (infinite ones included) that are <= x.
PlotSeries StepCurve(const std::string& label, std::vector<double> errors, double x_max) {
  PlotSeries p;
  p.label = label;
  p.markers = false;
  std::sort(errors.begin(), errors.end());
  const double n = static_cast<double>(std::max<std::size_t>(errors.size(), 1));
  p.x.push_back(0);
  p.y.push_back(0);
  for (std::size_t i = 0; i < errors.size() && errors[i] <= x_max; ++i) {
    p.x.push_back(errors[i]);
    p.y.push_back(p.y.back());
    p.x.push_back(errors[i]);
    p.y.push_back((i + 1) / n);
  }
  p.x.push_back(x_max);
  p.y.push_back(p.y.back());
  return p;
}

}  // namespace

std::vector<HomographySubset> PresentSubsets(const std::vector<HomographyRow>& rows) {
  bool illumination = false, viewpoint = false;
  for (const HomographyRow& row : rows) {
    for (const HomographyPairResult& r : row.results) {
      illumination |= SequenceSubset(r.sequence) == HomographySubset::kIllumination;
      viewpoint |= SequenceSubset(r.sequence) == HomographySubset::kViewpoint;
    }
  }
  std::vector<HomographySubset> out{HomographySubset::kAll};
  if (illumination) out.push_back(HomographySubset::kIllumination);
  if (viewpoint) out.push_back(HomographySubset::kViewpoint);
  return out;
}

std::string HomographyTable(const std::vector<HomographyRow>& rows) {
  std::vector<std::vector<std::string>> cells{{"method", "pairs", "failed", "acc@1", "acc@3",
                                               "acc@5", "MMA@1", "MMA@3", "MMA@5", "MMA@10",
                                               "matches", "s/pair"}};
  for (HomographySubset subset : PresentSubsets(rows)) {
    for (const HomographyRow& row : rows) {
      const HomographySummary s = SummarizeHomography(row.results, subset);
      cells.push_back({row.method + SubsetSuffix(subset), std::to_string(s.pairs),
                       std::to_string(s.failed), Format("%.3f", s.accuracy[0]),
                       Format("%.3f", s.accuracy[1]), Format("%.3f", s.accuracy[2]),
                       Format("%.3f", s.mma[0]), Format("%.3f", s.mma[2]),
                       Format("%.3f", s.mma[4]), Format("%.3f", s.mma[9]),
                       Format("%.1f", s.matches), Format("%.3f", s.seconds_per_pair)});
    }
  }
  return RenderTable(cells);
}

std::string PoseTable(const std::vector<PoseRow>& rows) {
  std::vector<std::vector<std::string>> cells{{"method", "pairs", "failed", "AUC@5", "AUC@10",
                                               "AUC@20", "precision", "matches", "s/pair"}};
  for (const PoseRow& row : rows) {
    const PoseSummary s = SummarizePose(row.results);
    cells.push_back({row.method, std::to_string(s.pairs), std::to_string(s.failed),
                     Format("%.1f", s.auc[0]), Format("%.1f", s.auc[1]), Format("%.1f", s.auc[2]),
                     Format("%.1f", s.precision), Format("%.1f", s.matches),
                     Format("%.3f", s.seconds_per_pair)});
  }
  return RenderTable(cells);
}

nlohmann::ordered_json ToJson(const HomographySummary& s) {
  nlohmann::ordered_json j;
  j["pairs"] = s.pairs;
  j["failed"] = s.failed;
  for (std::size_t i = 0; i < s.accuracy.size(); ++i) {
    j["acc@" + Format("%.0f", kHomographyAccuracyThresholds[i])] = s.accuracy[i];
  }
  for (int t = 1; t <= kMmaMaxThreshold; ++t) j["mma@" + std::to_string(t)] = s.mma[t - 1];
  j["matches"] = s.matches;
  j["seconds_per_pair"] = s.seconds_per_pair;
  return j;
}

nlohmann::ordered_json ToJson(const PoseSummary& s) {
  nlohmann::ordered_json j;
  j["pairs"] = s.pairs;
  j["failed"] = s.failed;
  for (std::size_t i = 0; i < s.auc.size(); ++i) {
    j["auc@" + Format("%.0f", kPoseAucThresholds[i])] = s.auc[i];
  }
  j["precision"] = s.precision;
  j["matches"] = s.matches;
  j["seconds_per_pair"] = s.seconds_per_pair;
  return j;
}

PoseSummary PoseSummaryFromJson(const nlohmann::ordered_json& j) {
  PoseSummary s;
  std::string key;
  try {
    key = "pairs", s.pairs = j.at(key).get<int>();
    key = "failed", s.failed = j.at(key).get<int>();
    for (std::size_t i = 0; i < s.auc.size(); ++i) {
      key = "auc@" + Format("%.0f", kPoseAucThresholds[i]);
      s.auc[i] = j.at(key).get<double>();
    }
    key = "precision", s.precision = j.at(key).get<double>();
    key = "matches", s.matches = j.at(key).get<double>();
    key = "seconds_per_pair", s.seconds_per_pair = j.at(key).get<double>();
  } catch (const nlohmann::json::exception& e) {
    RCM_THROW("pose summary JSON: field '", key, "': ", e.what());
  }
  return s;
}

nlohmann::ordered_json HomographyJson(const std::vector<HomographyRow>& rows) {
  nlohmann::ordered_json out = nlohmann::ordered_json::object();
  const std::vector<HomographySubset> subsets = PresentSubsets(rows);
  for (const HomographyRow& row : rows) {
    nlohmann::ordered_json j = ToJson(SummarizeHomography(row.results));
    for (HomographySubset subset : subsets) {
      if (subset == HomographySubset::kAll) continue;
      j[HomographySubsetName(subset)] = ToJson(SummarizeHomography(row.results, subset));
    }
    out[row.method] = j;
  }
  return out;
}

nlohmann::ordered_json PoseJson(const std::vector<PoseRow>& rows) {
  nlohmann::ordered_json out = nlohmann::ordered_json::object();
  for (const PoseRow& row : rows) out[row.method] = ToJson(SummarizePose(row.results));
  return out;
}

cv::Mat PlotMma(const std::vector<HomographyRow>& rows) {
  std::vector<cv::Mat> panels;
  for (HomographySubset subset : PresentSubsets(rows)) {
    std::vector<PlotSeries> series;
    for (const HomographyRow& row : rows) {
      const HomographySummary s = SummarizeHomography(row.results, subset);
      PlotSeries p;
      p.label = row.method + Format("  (MMA@3 %.2f)", s.mma[2]);
      for (int t = 1; t <= kMmaMaxThreshold; ++t) {
        p.x.push_back(t);
        p.y.push_back(s.mma[t - 1]);
      }
      series.push_back(p);
    }
    PlotOptions o;
    const int pairs = SummarizeHomography(rows.empty() ? std::vector<HomographyPairResult>{}
                                                       : rows.front().results,
                                          subset)
                          .pairs;
    o.title = (subset == HomographySubset::kAll ? std::string("Overall")
               : subset == HomographySubset::kIllumination ? std::string("Illumination")
                                                            : std::string("Viewpoint")) +
              " (" + std::to_string(pairs) + " pairs)";
    o.x_label = "threshold [px]";
    o.y_label = "MMA";
    o.x_min = 1;
    o.x_max = kMmaMaxThreshold;
    o.x_tick = 1;
    o.y_tick = 0.1;
    panels.push_back(RenderLinePlot(series, o));
  }
  return ConcatenatePlots(panels);
}

cv::Mat PlotHomographyAccuracy(const std::vector<HomographyRow>& rows) {
  constexpr double kMax = 10.0;
  std::vector<PlotSeries> series;
  for (const HomographyRow& row : rows) {
    std::vector<double> e;
    for (const HomographyPairResult& r : row.results) e.push_back(r.corner_error);
    const HomographySummary s = SummarizeHomography(row.results);
    series.push_back(StepCurve(row.method + Format("  (acc@3 %.2f)", s.accuracy[1]), e, kMax));
  }
  PlotOptions o;
  o.title = "Homography accuracy (" +
            std::to_string(rows.empty() ? 0 : rows.front().results.size()) + " pairs)";
  o.x_label = "mean corner error threshold [px]";
  o.y_label = "share of pairs";
  o.x_max = kMax;
  o.x_tick = 1;
  o.y_tick = 0.1;
  return RenderLinePlot(series, o);
}

cv::Mat PlotPoseErrorCdf(const std::vector<PoseRow>& rows) {
  constexpr double kMax = 30.0;
  std::vector<PlotSeries> series;
  for (const PoseRow& row : rows) {
    std::vector<double> e;
    for (const PosePairResult& r : row.results) e.push_back(r.pose_error());
    const PoseSummary s = SummarizePose(row.results);
    series.push_back(StepCurve(row.method + Format("  (AUC@10 %.1f)", s.auc[1]), e, kMax));
  }
  PlotOptions o;
  o.title = "Relative pose error (" +
            std::to_string(rows.empty() ? 0 : rows.front().results.size()) + " pairs)";
  o.x_label = "pose error: max(rotation, translation angle) [deg]";
  o.y_label = "share of pairs";
  o.x_max = kMax;
  o.x_tick = 5;
  o.y_tick = 0.1;
  return RenderLinePlot(series, o);
}

void WriteJsonFile(const std::filesystem::path& path, const nlohmann::ordered_json& json) {
  const std::filesystem::path dir = path.parent_path();
  std::error_code ec;
  if (!dir.empty() && !std::filesystem::is_directory(dir, ec)) {
    RCM_THROW("cannot write ", path.string(), ": folder ", dir.string(), " does not exist");
  }
  std::ofstream out(path);
  if (!out) RCM_THROW("cannot write ", path.string());
  out << json.dump(2) << "\n";
  if (!out) RCM_THROW("error writing ", path.string());
}

}  // namespace rcm
