// `rcm eval homography DIR...` and `rcm eval pose PAIRS IMAGE_ROOT`: the
// paper's benchmarks for one or several matchers side by side (see
// docs/eval.md for the protocols). Prints one table row per method on stdout,
// progress on stderr; optionally a JSON summary (--json), a report folder
// with plots and match pictures (--report) and a per-pair JSONL log
// (--results, --resume).
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <opencv2/core.hpp>

#include "rcm/eval/homography_benchmark.h"
#include "rcm/eval/pose_benchmark.h"
#include "rcm/eval/report.h"
#include "rcm/eval/runner.h"
#include "rcm/io/image.h"
#include "rcm/matching/matcher.h"
#include "rcm/util/check.h"
#include "tools/commands.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

const std::vector<std::string> kMethods = {"rcm", "rcm-lite", "sift", "orb", "akaze"};

// Options of both benchmarks.
struct EvalCommonOptions {
  std::vector<std::string> methods;
  std::vector<std::string> weights;  // PATH or METHOD=PATH
  MatcherOptions matcher;            // method and weights set per row
  std::string ransac = "ransac";
  double ransac_threshold = 0.0;  // 0: the benchmark's default
  int seed = 0;
  int max_pairs = 0;
  std::string json;
  std::string report;
  int report_pairs = 3;
  std::string results;
  bool resume = false;
  bool quiet = false;
};

struct HomographyCommandOptions {
  std::vector<std::string> dirs;
  std::string resize = "none";  // given to the matcher: points come back in original pixels
  EvalCommonOptions common;
};

struct PoseCommandOptions {
  std::string pairs;
  std::string image_root;
  std::string resize = "none";
  double epi_threshold = 0.0;  // 0: 1e-4, or 5e-4 with --scannet
  bool scannet = false;
  EvalCommonOptions common;
};

struct MethodRow {
  std::string label;
  MatcherOptions options;
  std::string settings;  // identifies the row's results in the log
};

// One row per distinct method, in the order given, with its weights.
std::vector<MethodRow> MakeRows(const EvalCommonOptions& o) {
  std::vector<std::string> names = o.methods.empty() ? std::vector<std::string>{"rcm"} : o.methods;
  std::vector<MethodRow> rows;
  std::set<std::string> seen;
  std::string plain_weights;
  std::map<std::string, std::string> method_weights;
  for (const std::string& w : o.weights) {
    const auto eq = w.find('=');
    const std::string prefix = eq == std::string::npos ? "" : w.substr(0, eq);
    if (prefix == "rcm" || prefix == "rcm-lite") {
      method_weights[prefix] = w.substr(eq + 1);
    } else if (!prefix.empty() && std::find(kMethods.begin(), kMethods.end(), prefix) !=
                                      kMethods.end()) {
      RCM_THROW("--weights ", w, ": ", prefix, " takes no weights");
    } else {
      if (!plain_weights.empty()) {
        RCM_THROW("--weights given twice without a method; write rcm=PATH and rcm-lite=PATH");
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
    const bool learned =
        row.options.method == MatcherMethod::kRcm || row.options.method == MatcherMethod::kRcmLite;
    if (learned) {
      const auto it = method_weights.find(name);
      row.options.weights = it != method_weights.end() ? it->second : plain_weights;
    } else {
      row.options.weights.clear();
    }
    row.options.Check();
    std::ostringstream s;
    s << "method=" << name;
    if (learned) {
      s << " weights=" << (row.options.weights.empty() ? DefaultWeightsPath(row.options.method)
                                                        : row.options.weights)
        << " max_keypoints=" << row.options.max_keypoints
        << " match_threshold=" << row.options.match_threshold
        << " keypoint_threshold=" << row.options.keypoint_threshold;
    } else {
      s << " max_features=" << row.options.max_features << " ratio=" << row.options.ratio;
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
std::string PrepareOutputs(const EvalCommonOptions& o) {
  CheckFolderOf(o.json, "--json");
  CheckFolderOf(o.results, "--results");
  RCM_CHECK(o.report_pairs >= 0, "--report-pairs must be >= 0, got ", o.report_pairs);
  RCM_CHECK(o.max_pairs >= 0, "--max-pairs must be >= 0, got ", o.max_pairs);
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

RansacOptions MakeRansac(const EvalCommonOptions& o, RansacOptions defaults) {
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

RunOptions MakeRun(const EvalCommonOptions& o, const MethodRow& row, ResultsLog* log) {
  RunOptions run;
  run.label = row.label;
  run.max_pairs = o.max_pairs;
  run.log = log;
  run.progress = o.quiet ? nullptr : &std::cerr;
  if (!o.report.empty() && o.report_pairs > 0) {
    run.picture_pairs = o.report_pairs;
    run.picture_dir = fs::path(o.report) / "matches" / row.label;
  }
  return run;
}

void WritePlot(const fs::path& path, const cv::Mat& plot) {
  WriteImage(path.string(), plot);
  std::cout << "wrote " << path.string() << "\n";
}

template <typename Row>
void PrintFailures(const std::vector<Row>& rows) {
  for (const Row& row : rows) {
    int failed = 0;
    for (const auto& r : row.results) failed += r.failed;
    if (failed > 0) {
      std::cout << row.method << ": " << failed << " of " << row.results.size()
                << " pairs failed (an image did not load or the matcher failed; they count "
                   "as wrong)\n";
    }
  }
}

void RunHomographyCommand(const HomographyCommandOptions& o) {
  const EvalCommonOptions& c = o.common;
  std::vector<MethodRow> rows = MakeRows(c);
  const int resize = ParseResize(o.resize);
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
  std::cerr << "homography: " << n << " pairs from " << sequences.size()
            << " sequence(s); H by " << RobustMethodName(homography.ransac.method) << " at "
            << homography.ransac.threshold << " px, seed " << homography.ransac.seed
            << "; matcher resize " << (resize ? std::to_string(resize) : "none") << std::endl;
  if (log != nullptr && log->resumed() > 0) {
    std::cerr << "resuming: " << log->resumed() << " records in " << log_path << std::endl;
  }

  std::vector<HomographyRow> results;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    RunOptions run = MakeRun(c, rows[i], log.get());
    run.settings = rows[i].settings + " ransac=" + RobustMethodName(homography.ransac.method) +
                   " threshold=" + std::to_string(homography.ransac.threshold) +
                   " seed=" + std::to_string(homography.ransac.seed);
    results.push_back({rows[i].label, RunHomographyEval(*matchers[i], pairs, homography, run)});
  }

  std::cout << HomographyTable(results);
  PrintFailures(results);
  const auto json = HomographyJson(results);
  if (!c.json.empty()) {
    WriteJsonFile(c.json, json);
    std::cout << "wrote " << c.json << "\n";
  }
  if (!c.report.empty()) {
    const fs::path dir(c.report);
    WriteJsonFile(dir / "summary.json", json);
    WritePlot(dir / "mma.png", PlotMma(results));
    WritePlot(dir / "homography_accuracy.png", PlotHomographyAccuracy(results));
  }
  if (log != nullptr) std::cout << "per-pair results in " << log_path << "\n";
}

void RunPoseCommand(const PoseCommandOptions& o) {
  const EvalCommonOptions& c = o.common;
  std::vector<MethodRow> rows = MakeRows(c);
  const int resize = ParseResize(o.resize);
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
  std::cerr << "pose: " << n << " pairs from " << o.pairs << "; E by "
            << RobustMethodName(eval.pose.ransac.method) << " at " << eval.pose.ransac.threshold
            << " px / mean focal, confidence " << eval.pose.ransac.confidence << ", seed "
            << eval.pose.ransac.seed << "; resize " << (resize ? std::to_string(resize) : "none")
            << "; precision at epipolar error < " << eval.epipolar_threshold << std::endl;
  if (log != nullptr && log->resumed() > 0) {
    std::cerr << "resuming: " << log->resumed() << " records in " << log_path << std::endl;
  }

  std::vector<PoseRow> results;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    RunOptions run = MakeRun(c, rows[i], log.get());
    std::ostringstream s;
    s << rows[i].settings << " ransac=" << RobustMethodName(eval.pose.ransac.method)
      << " threshold=" << eval.pose.ransac.threshold << " seed=" << eval.pose.ransac.seed
      << " resize=" << resize << " epi=" << eval.epipolar_threshold
      << " root=" << fs::absolute(o.image_root).string();
    run.settings = s.str();
    results.push_back(
        {rows[i].label, RunPoseEval(*matchers[i], pairs, o.image_root, resize, eval, run)});
  }

  std::cout << PoseTable(results);
  PrintFailures(results);
  const auto json = PoseJson(results);
  if (!c.json.empty()) {
    WriteJsonFile(c.json, json);
    std::cout << "wrote " << c.json << "\n";
  }
  if (!c.report.empty()) {
    const fs::path dir(c.report);
    WriteJsonFile(dir / "summary.json", json);
    WritePlot(dir / "pose_error_cdf.png", PlotPoseErrorCdf(results));
  }
  if (log != nullptr) std::cout << "per-pair results in " << log_path << "\n";
}

void AddCommonOptions(CLI::App* cmd, EvalCommonOptions& o, const char* threshold_help) {
  cmd->add_option("--method", o.methods,
                  "Matchers, comma-separated or repeated: rcm, rcm-lite, sift, orb, akaze "
                  "(default: rcm)")
      ->delimiter(',')
      ->allow_extra_args(false)
      ->check(CLI::IsMember(kMethods));
  cmd->add_option("--weights", o.weights,
                  "RCM weights: PATH (for the rcm rows) or rcm=PATH / rcm-lite=PATH; default: "
                  "the shipped models")
      ->delimiter(',')
      ->allow_extra_args(false);
  cmd->add_option("--device", o.matcher.device, "RCM: cpu, cuda or cuda:N")->capture_default_str();
  cmd->add_option("--threads", o.matcher.threads, "CPU threads (0: library default)")
      ->capture_default_str();
  cmd->add_option("--max-keypoints", o.matcher.max_keypoints, "RCM: source keypoints kept")
      ->capture_default_str();
  cmd->add_option("--match-threshold", o.matcher.match_threshold,
                  "RCM: coarse match probability threshold")
      ->capture_default_str();
  cmd->add_option("--max-features", o.matcher.max_features, "SIFT/ORB: features per image")
      ->capture_default_str();
  cmd->add_option("--ratio", o.matcher.ratio, "SIFT/ORB/AKAZE: Lowe's ratio test threshold")
      ->capture_default_str();
  cmd->add_option("--ransac", o.ransac, "Robust estimator: ransac (the paper's) or magsac")
      ->check(CLI::IsMember({"ransac", "magsac"}))
      ->capture_default_str();
  cmd->add_option("--ransac-threshold", o.ransac_threshold, threshold_help);
  cmd->add_option("--seed", o.seed, "Seed of OpenCV's RNG before each estimation")
      ->capture_default_str();
  cmd->add_option("--max-pairs", o.max_pairs, "Evaluate only the first N pairs (0: all)")
      ->capture_default_str();
  cmd->add_option("--json", o.json, "Write the summary per method to FILE.json");
  cmd->add_option("--report", o.report,
                  "Write a report folder: summary.json, plots (PNG), match pictures, "
                  "results.jsonl");
  cmd->add_option("--report-pairs", o.report_pairs,
                  "Match pictures for the first N pairs per method in --report")
      ->capture_default_str();
  cmd->add_option("--results", o.results,
                  "Per-pair results as JSON lines, written as pairs complete (default with "
                  "--report: DIR/results.jsonl)");
  cmd->add_flag("--resume", o.resume,
                "Keep the --results log and skip the pairs already in it (same method and "
                "settings)");
  cmd->add_flag("--quiet", o.quiet, "No progress on stderr");
}

}  // namespace

void AddEvalCommand(CLI::App& app) {
  CLI::App* eval =
      app.add_subcommand("eval", "Benchmarks of the paper: homography (HPatches) and relative "
                                 "pose (MegaDepth/ScanNet-style pairs), several methods side by "
                                 "side");
  eval->require_subcommand(1);

  auto h = std::make_shared<HomographyCommandOptions>();
  CLI::App* hcmd = eval->add_subcommand(
      "homography",
      "HPatches-layout folders (1.*, k.*, H_1_k); a folder of sequences is expanded. Reports "
      "acc@1/3/5 px (mean corner error, H by RANSAC), MMA@1..10 px and matches");
  hcmd->add_option("dirs", h->dirs, "Sequence folders, or folders of sequence folders")
      ->required();
  hcmd->add_option("--resize", h->resize,
                   "Let the matcher resize both images to this long side, or 'none' (as rcm "
                   "match --resize: matches and errors stay in the original pixels)")
      ->capture_default_str();
  AddCommonOptions(hcmd, h->common, "RANSAC reprojection threshold in px (default 3)");
  hcmd->callback([h] { RunHomographyCommand(*h); });

  auto p = std::make_shared<PoseCommandOptions>();
  CLI::App* pcmd = eval->add_subcommand(
      "pose",
      "SuperGlue-format pairs file (name0 name1 rot0 rot1 K0 K1 T_0to1). Reports AUC@5/10/20 "
      "deg of the pose from an essential matrix, matching precision and matches");
  pcmd->add_option("pairs", p->pairs, "Pairs file")->required();
  pcmd->add_option("image_root", p->image_root, "Folder the image names are relative to")
      ->required();
  pcmd->add_option("--resize", p->resize,
                   "Resize both images so the long side has this many pixels (K is scaled), "
                   "or 'none'; the paper: 1216 for MegaDepth")
      ->capture_default_str();
  pcmd->add_option("--epi-threshold", p->epi_threshold,
                   "Precision: symmetric epipolar error threshold in normalised coordinates "
                   "(default 1e-4, MegaDepth-like; 5e-4 with --scannet)");
  pcmd->add_flag("--scannet", p->scannet, "ScanNet-like data: epipolar threshold 5e-4");
  AddCommonOptions(pcmd, p->common,
                   "RANSAC threshold in px, divided by the mean focal length (default 0.5)");
  pcmd->callback([p] { RunPoseCommand(*p); });
}

}  // namespace rcm
