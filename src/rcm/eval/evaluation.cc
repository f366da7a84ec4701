#include "rcm/eval/evaluation.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <memory>
#include <set>
#include <sstream>

#include <opencv2/core.hpp>

#include "rcm/eval/homography_benchmark.h"
#include "rcm/eval/pose_benchmark.h"
#include "rcm/eval/report.h"
#include "rcm/eval/runner.h"
#include "rcm/io/image.h"
#include "rcm/util/check.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;


// A matcher that keeps the matches of every image pair it has seen, keyed by
// the images' contents: a second pass over a benchmark (another RANSAC seed)
// takes them from here instead of matching again. The matchers are
// deterministic, so equal images give equal matches.
class RememberingMatcher : public Matcher {
 public:
  explicit RememberingMatcher(Matcher& matcher) : matcher_(matcher) {}
  Matches Match(const cv::Mat& image0, const cv::Mat& image1) override {
    const std::pair<uint64_t, uint64_t> key{ContentHash(image0), ContentHash(image1)};
    const auto it = remembered_.find(key);
    if (it != remembered_.end()) return it->second;
    Matches matches = matcher_.Match(image0, image1);
    remembered_.emplace(key, matches);
    return matches;
  }
  std::string Name() const override { return matcher_.Name(); }

 private:
  // FNV-1a over the size, type and pixels.
  static uint64_t ContentHash(const cv::Mat& image) {
    uint64_t h = 1469598103934665603ull;
    auto add = [&h](const unsigned char* p, size_t n) {
      for (size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 1099511628211ull;
    };
    const int header[3] = {image.rows, image.cols, image.type()};
    add(reinterpret_cast<const unsigned char*>(header), sizeof(header));
    for (int y = 0; y < image.rows; ++y) add(image.ptr(y), image.cols * image.elemSize());
    return h;
  }
  Matcher& matcher_;
  std::map<std::pair<uint64_t, uint64_t>, Matches> remembered_;
};

// Runs one method over the benchmark once per seed (EvaluationOptions::seeds)
// and pools the per-pair results; run_once(matcher, seed, run) runs one pass.
// Passes after the first take the matches from the first (and their matching
// time), and draw no pictures.
template <typename Result, typename RunOnce>
std::vector<Result> RunSeeds(const EvaluationOptions& c, Matcher& matcher, RunOptions run,
                             const RunOnce& run_once) {
  if (c.seeds == 1) return run_once(matcher, c.seed, run);
  RememberingMatcher remembering(matcher);
  std::vector<Result> pooled = run_once(remembering, c.seed, run);
  const size_t pairs = pooled.size();  // the first pass, with its matching times
  run.picture_pairs = 0;
  for (int k = 1; k < c.seeds; ++k) {
    std::vector<Result> results = run_once(remembering, c.seed + k, run);
    for (size_t i = 0; i < results.size() && i < pairs; ++i) {
      results[i].seconds = pooled[i].seconds;
    }
    pooled.insert(pooled.end(), results.begin(), results.end());
  }
  return pooled;
}

// "seed 3", or "seeds 0-4 (each pair's matches scored with each)".
std::string SeedsText(const EvaluationOptions& c) {
  if (c.seeds == 1) return "seed " + std::to_string(c.seed);
  return "seeds " + std::to_string(c.seed) + "-" + std::to_string(c.seed + c.seeds - 1) +
         " (each pair matched once, scored with each)";
}

// The note under a table whose figures pool several seeds.
void NoteSeeds(const EvaluationOptions& c, int pairs, std::vector<std::string>& notes) {
  if (c.seeds == 1) return;
  notes.push_back("figures over " + std::to_string(c.seeds) + " RANSAC " + SeedsText(c) +
                  ": every pair counts once per seed (" + std::to_string(pairs) + " pairs x " +
                  std::to_string(c.seeds) + ")");
}

struct MethodRow {
  std::string label;
  MatcherOptions options;
  std::string settings;  // identifies the row's results in the log
};

// One row per distinct method, in the order given, with its weights: a
// METHOD=PATH entry for that method; a plain PATH for the RCM rows, or for the
// ALIKE rows when no RCM method is listed; else the default
// (DefaultWeightsPath).
std::vector<MethodRow> MakeRows(const EvaluationOptions& o) {
  std::vector<std::string> names = o.methods.empty() ? std::vector<std::string>{"rcm"} : o.methods;
  std::vector<MethodRow> rows;
  std::set<std::string> seen;
  std::string plain_weights;
  std::map<std::string, std::string> method_weights;
  bool any_rcm = false;
  for (const std::string& name : names) any_rcm = any_rcm || IsRcm(ParseMatcherMethod(name));
  for (const std::string& w : o.weights) {
    const auto eq = w.find('=');
    const std::string prefix = eq == std::string::npos ? "" : w.substr(0, eq);
    if (prefix == "rcm" || prefix == "rcm-lite" || prefix == "alike-n" || prefix == "alike-l") {
      method_weights[prefix] = w.substr(eq + 1);
    } else if (!prefix.empty() && std::find(EvaluationMethods().begin(), EvaluationMethods().end(), prefix) !=
                                      EvaluationMethods().end()) {
      RCM_THROW("--weights ", w, ": ", prefix, " takes no weights");
    } else {
      if (!plain_weights.empty()) {
        RCM_THROW("--weights given twice without a method; write METHOD=PATH (rcm, rcm-lite, "
                  "alike-n, alike-l)");
      }
      plain_weights = w;
    }
  }
  for (const std::string& name : names) {
    if (!seen.insert(name).second) continue;
    MethodRow row;
    row.label = name;
    row.options = o.matcher;
    row.options.method = ParseMatcherMethod(name);
    row.options.resize_long_side = 0;  // eval resizes (pose --resize) itself
    if (TakesWeights(row.options.method)) {
      const auto it = method_weights.find(name);
      const bool plain = IsRcm(row.options.method) || !any_rcm;
      row.options.weights = it != method_weights.end() ? it->second
                            : plain                    ? plain_weights
                                                       : "";
    } else {
      row.options.weights.clear();
    }
    row.options.Check();
    std::ostringstream s;
    s << "method=" << name;
    if (TakesWeights(row.options.method)) {
      s << " weights=" << (row.options.weights.empty() ? DefaultWeightsPath(row.options.method)
                                                        : row.options.weights);
    }
    if (IsRcm(row.options.method)) {
      s << " max_keypoints=" << row.options.max_keypoints << " match_threshold=";
      // Unset: the weights' calibrated value (or the paper's), named as such.
      if (row.options.match_threshold) {
        s << *row.options.match_threshold;
      } else {
        s << "weights";
      }
      s << " keypoint_threshold=" << row.options.keypoint_threshold;
      // Only when set, so that float32 results logs resume as before.
      if (row.options.precision != Precision::kFloat32) {
        s << " precision=" << PrecisionName(row.options.precision);
      }
      // Only when set (unset: the weights' own bound, which the weights name).
      if (row.options.max_fine_std) s << " max_fine_std=" << *row.options.max_fine_std;
    } else if (IsAlike(row.options.method)) {
      s << " max_features=" << row.options.max_features << " mutual_nn";
    } else {
      s << " max_features=" << row.options.max_features << " ratio=" << row.options.ratio;
    }
    // Only when set, as precision above.
    for (std::size_t i = 0; i < row.options.scale_search.size(); ++i) {
      s << (i == 0 ? " scale_search=" : ",") << row.options.scale_search[i];
    }
    if (!row.options.scale_search.empty() && row.options.scale_search_below > 0) {
      s << " scale_search_below=" << row.options.scale_search_below;
    }
    // Only when set (unset: the weights' own setting, which the weights name).
    if (row.options.zoom_gap) s << " zoom_gap=" << *row.options.zoom_gap;
    if (row.options.epipolar_band) s << " epipolar_band=" << *row.options.epipolar_band;
    if (row.options.peak_ratio) s << " peak_ratio=" << *row.options.peak_ratio;
    if (row.options.rotation_search_below) {
      s << " rotation_search_below=" << *row.options.rotation_search_below;
    }
    if (row.options.source_offset) {
      s << " source_offset=" << (*row.options.source_offset)[0] << ","
        << (*row.options.source_offset)[1];
    }
    row.settings = s.str();
    rows.push_back(row);
  }
  return rows;
}

void CheckFolderOf(const std::string& path, const char* flag) {
  if (path.empty()) return;
  const fs::path dir = fs::path(path).parent_path();
  std::error_code ec;
  if (!dir.empty() && !fs::is_directory(dir, ec)) {
    RCM_THROW("cannot write ", flag, " ", path, ": folder ", dir.string(), " does not exist");
  }
}

// Output locations; creates the report folder. Returns the results log path.
std::string PrepareOutputs(const EvaluationOptions& o) {
  CheckFolderOf(o.json, "--json");
  CheckFolderOf(o.results, "--results");
  RCM_CHECK(o.report_pairs >= 0, "--report-pairs must be >= 0, got ", o.report_pairs);
  RCM_CHECK(o.max_pairs >= 0, "--max-pairs must be >= 0, got ", o.max_pairs);
  RCM_CHECK(o.seeds >= 1, "--seeds must be >= 1, got ", o.seeds);
  if (!o.report.empty()) {
    std::error_code ec;
    fs::create_directories(o.report, ec);
    if (!fs::is_directory(o.report, ec)) {
      RCM_THROW("cannot create the --report folder ", o.report);
    }
  }
  if (!o.results.empty()) return o.results;
  if (!o.report.empty()) return (fs::path(o.report) / "results.jsonl").string();
  RCM_CHECK(!o.resume, "--resume needs --results FILE or --report DIR (where the log is kept)");
  return "";
}

RansacOptions MakeRansac(const EvaluationOptions& o, RansacOptions defaults) {
  defaults.method = ParseRobustMethod(o.ransac);
  if (o.ransac_threshold != 0.0) defaults.threshold = o.ransac_threshold;
  defaults.seed = o.seed;
  defaults.Check();
  return defaults;
}

std::vector<std::unique_ptr<Matcher>> CreateMatchers(const std::vector<MethodRow>& rows) {
  std::vector<std::unique_ptr<Matcher>> matchers;
  for (const MethodRow& row : rows) matchers.push_back(CreateMatcher(row.options));
  return matchers;
}

RunOptions MakeRun(const EvaluationOptions& o, const MethodRow& row, ResultsLog* log) {
  RunOptions run;
  run.label = row.label;
  run.max_pairs = o.max_pairs;
  run.log = log;
  run.progress = o.progress;
  if (!o.report.empty() && o.report_pairs > 0) {
    run.picture_pairs = o.report_pairs;
    run.picture_dir = fs::path(o.report) / "matches" / row.label;
  }
  return run;
}

void WritePlot(const fs::path& path, const cv::Mat& plot, std::vector<std::string>& notes) {
  WriteImage(path.string(), plot);
  notes.push_back("wrote " + path.string());
}

// A note per method with failed pairs; whether every pair of every method failed.
template <typename Row>
bool NoteFailures(const std::vector<Row>& rows, std::vector<std::string>& notes) {
  bool all_failed = !rows.empty();
  for (const Row& row : rows) {
    int failed = 0;
    for (const auto& r : row.results) failed += r.failed;
    if (failed > 0) {
      notes.push_back(row.method + ": " + std::to_string(failed) + " of " +
                      std::to_string(row.results.size()) +
                      " pairs failed (an image did not load or the matcher failed; they count "
                      "as wrong)");
    }
    all_failed = all_failed && failed == static_cast<int>(row.results.size());
  }
  return all_failed;
}

}  // namespace

const std::vector<std::string>& EvaluationMethods() {
  static const std::vector<std::string> methods = {"rcm",   "rcm-lite", "sift",   "orb",
                                                   "akaze", "alike-n",  "alike-l"};
  return methods;
}

EvaluationResult EvaluateHomography(const HomographyEvaluationOptions& o) {
  const EvaluationOptions& c = o.common;
  RCM_CHECK(o.resize_long_side >= 0, "resize must be >= 0 (0: native size), got ",
            o.resize_long_side);
  RCM_CHECK(!o.dirs.empty(), "no homography folders given");
  std::vector<MethodRow> rows = MakeRows(c);
  const int resize = o.resize_long_side;
  for (MethodRow& row : rows) {
    row.options.resize_long_side = resize;
    row.settings += " resize=" + std::to_string(resize);
  }
  HomographyOptions homography;
  homography.ransac = MakeRansac(c, homography.ransac);
  const std::string log_path = PrepareOutputs(c);

  std::vector<fs::path> dirs(o.dirs.begin(), o.dirs.end());
  std::vector<HomographyPair> pairs;
  const std::vector<fs::path> sequences = FindHomographySequences(dirs);
  for (const fs::path& dir : sequences) {
    for (HomographyPair& p : LoadHomographySequence(dir)) pairs.push_back(p);
  }
  if (c.matcher.threads > 0) cv::setNumThreads(c.matcher.threads);
  std::vector<std::unique_ptr<Matcher>> matchers = CreateMatchers(rows);
  std::unique_ptr<ResultsLog> log;
  if (!log_path.empty()) log = std::make_unique<ResultsLog>(log_path, c.resume);

  const int n = c.max_pairs > 0 ? std::min<int>(c.max_pairs, pairs.size()) : pairs.size();
  if (c.progress) *c.progress << "homography: " << n << " pairs from " << sequences.size()
            << " sequence(s); H by " << RobustMethodName(homography.ransac.method) << " at "
            << homography.ransac.threshold << " px, " << SeedsText(c)
            << "; matcher resize " << (resize ? std::to_string(resize) : "none") << std::endl;
  if (log != nullptr && log->resumed() > 0 && c.progress) {
    *c.progress << "resuming: " << log->resumed() << " records in " << log_path << std::endl;
  }

  std::vector<HomographyRow> results;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    auto run_once = [&](Matcher& matcher, int seed, RunOptions run) {
      HomographyOptions h = homography;
      h.ransac.seed = seed;
      run.settings = rows[i].settings + " ransac=" + RobustMethodName(h.ransac.method) +
                     " threshold=" + std::to_string(h.ransac.threshold) +
                     " seed=" + std::to_string(seed);
      return RunHomographyEval(matcher, pairs, h, run);
    };
    results.push_back({rows[i].label, RunSeeds<HomographyPairResult>(
                                          c, *matchers[i], MakeRun(c, rows[i], log.get()),
                                          run_once)});
  }

  EvaluationResult out;
  out.table = HomographyTable(results);
  out.pairs = n;
  NoteSeeds(c, n, out.notes);
  out.all_failed = n > 0 && NoteFailures(results, out.notes);
  out.json = HomographyJson(results);
  if (!c.json.empty()) {
    WriteJsonFile(c.json, out.json);
    out.notes.push_back("wrote " + c.json);
  }
  if (!c.report.empty()) {
    const fs::path dir(c.report);
    WriteJsonFile(dir / "summary.json", out.json);
    WritePlot(dir / "mma.png", PlotMma(results), out.notes);
    WritePlot(dir / "homography_accuracy.png", PlotHomographyAccuracy(results), out.notes);
  }
  if (log != nullptr) out.notes.push_back("per-pair results in " + log_path);
  return out;
}

EvaluationResult EvaluatePose(const PoseEvaluationOptions& o) {
  const EvaluationOptions& c = o.common;
  RCM_CHECK(o.resize_long_side >= 0, "resize must be >= 0 (0: native size), got ",
            o.resize_long_side);
  std::vector<MethodRow> rows = MakeRows(c);
  const int resize = o.resize_long_side;
  PoseEvalOptions eval;
  eval.pose.ransac = MakeRansac(c, eval.pose.ransac);
  eval.epipolar_threshold = o.epi_threshold > 0 ? o.epi_threshold : (o.scannet ? 5e-4 : 1e-4);
  RCM_CHECK(o.epi_threshold >= 0, "--epi-threshold must be > 0, got ", o.epi_threshold);
  eval.Check();
  const std::string log_path = PrepareOutputs(c);

  const std::vector<PosePair> pairs = ReadPosePairs(o.pairs);
  std::error_code ec;
  if (!fs::is_directory(o.image_root, ec)) {
    RCM_THROW("image root ", o.image_root, " is not a folder");
  }
  if (c.matcher.threads > 0) cv::setNumThreads(c.matcher.threads);
  std::vector<std::unique_ptr<Matcher>> matchers = CreateMatchers(rows);
  std::unique_ptr<ResultsLog> log;
  if (!log_path.empty()) log = std::make_unique<ResultsLog>(log_path, c.resume);

  const int n = c.max_pairs > 0 ? std::min<int>(c.max_pairs, pairs.size()) : pairs.size();
  if (c.progress) *c.progress << "pose: " << n << " pairs from " << o.pairs << "; E by "
            << RobustMethodName(eval.pose.ransac.method) << " at " << eval.pose.ransac.threshold
            << " px / mean focal, confidence " << eval.pose.ransac.confidence << ", "
            << SeedsText(c) << "; resize " << (resize ? std::to_string(resize) : "none")
            << "; precision at epipolar error < " << eval.epipolar_threshold << std::endl;
  if (log != nullptr && log->resumed() > 0 && c.progress) {
    *c.progress << "resuming: " << log->resumed() << " records in " << log_path << std::endl;
  }

  std::vector<PoseRow> results;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    auto run_once = [&](Matcher& matcher, int seed, RunOptions run) {
      PoseEvalOptions e = eval;
      e.pose.ransac.seed = seed;
      std::ostringstream s;
      s << rows[i].settings << " ransac=" << RobustMethodName(e.pose.ransac.method)
        << " threshold=" << e.pose.ransac.threshold << " seed=" << seed << " resize=" << resize
        << " epi=" << e.epipolar_threshold << " root=" << fs::absolute(o.image_root).string();
      run.settings = s.str();
      return RunPoseEval(matcher, pairs, o.image_root, resize, e, run);
    };
    results.push_back({rows[i].label,
                       RunSeeds<PosePairResult>(c, *matchers[i], MakeRun(c, rows[i], log.get()),
                                                run_once)});
  }

  EvaluationResult out;
  out.table = PoseTable(results);
  out.pairs = n;
  NoteSeeds(c, n, out.notes);
  out.all_failed = n > 0 && NoteFailures(results, out.notes);
  out.json = PoseJson(results);
  if (!c.json.empty()) {
    WriteJsonFile(c.json, out.json);
    out.notes.push_back("wrote " + c.json);
  }
  if (!c.report.empty()) {
    const fs::path dir(c.report);
    WriteJsonFile(dir / "summary.json", out.json);
    WritePlot(dir / "pose_error_cdf.png", PlotPoseErrorCdf(results), out.notes);
  }
  if (log != nullptr) out.notes.push_back("per-pair results in " + log_path);
  return out;
}

}  // namespace rcm
