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

#include "rcm/eval/evaluation.h"
#include "rcm/util/check.h"
#include "rcm/util/cpus.h"
#include "tools/commands.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

struct EvalCommonFlags {
  EvaluationOptions options;
  bool quiet = false;
};

struct HomographyCommandOptions {
  std::vector<std::string> dirs;
  std::string resize = "none";  // given to the matcher: points come back in original pixels
  EvalCommonFlags common;
};

struct PoseCommandOptions {
  std::string pairs;
  std::string image_root;
  std::string resize = "none";
  double epi_threshold = 0.0;  // 0: 1e-4, or 5e-4 with --scannet
  bool scannet = false;
  EvalCommonFlags common;
};

EvaluationOptions Common(const EvalCommonFlags& f) {
  EvaluationOptions o = f.options;
  o.progress = f.quiet ? nullptr : &std::cerr;
  o.matcher.threads = ThreadsOrAllCpus(o.matcher.threads);
  cv::setNumThreads(o.matcher.threads);
  return o;
}

// Prints the table and notes; a run where every pair failed is an error.
void Finish(const EvaluationResult& r) {
  std::cout << r.table;
  for (const auto& note : r.notes) std::cout << note << "\n";
  RCM_CHECK(!r.all_failed, "every pair failed (see the warnings above): nothing was measured");
}

void RunHomographyCommand(const HomographyCommandOptions& o) {
  HomographyEvaluationOptions h;
  h.dirs = o.dirs;
  h.resize_long_side = ParseResize(o.resize);
  h.common = Common(o.common);
  Finish(EvaluateHomography(h));
}

void RunPoseCommand(const PoseCommandOptions& o) {
  PoseEvaluationOptions p;
  p.pairs = o.pairs;
  p.image_root = o.image_root;
  p.resize_long_side = ParseResize(o.resize);
  p.epi_threshold = o.epi_threshold;
  p.scannet = o.scannet;
  p.common = Common(o.common);
  Finish(EvaluatePose(p));
}

void AddCommonOptions(CLI::App* cmd, EvalCommonFlags& flags, const char* threshold_help) {
  EvaluationOptions& o = flags.options;
  cmd->add_option("--method", o.methods,
                  "Matchers, comma-separated or repeated: rcm, rcm-lite, sift, orb, akaze, "
                  "alike-n, alike-l (default: rcm)")
      ->delimiter(',')
      ->allow_extra_args(false)
      ->check(CLI::IsMember(EvaluationMethods()));
  cmd->add_option("--weights", o.weights,
                  "Weights: METHOD=PATH (rcm, rcm-lite, alike-n, alike-l) or PATH (for the rcm "
                  "rows, or the alike rows when no rcm method is listed); default: the shipped "
                  "models, $RCM_SHARED_DIR/pretrained/alike-{n,l}.safetensors")
      ->delimiter(',')
      ->allow_extra_args(false);
  cmd->add_option("--device", o.matcher.device, "RCM/ALIKE: cpu, cuda or cuda:N")
      ->capture_default_str();
  cmd->add_option("--threads", o.matcher.threads, "CPU threads (0: one per CPU available)")
      ->capture_default_str();
  cmd->add_option("--max-keypoints", o.matcher.max_keypoints, "RCM: source keypoints kept")
      ->capture_default_str();
  AddMatchThresholdOption(cmd, &o.matcher.match_threshold);
  AddMaxFineStdOption(cmd, &o.matcher.max_fine_std);
  AddSourceOffsetOption(cmd, &o.matcher.source_offset);
  AddPrecisionOption(cmd, &o.matcher.precision);
  AddScaleSearchOption(cmd, &o.matcher);
  cmd->add_option("--max-features", o.matcher.max_features, "SIFT/ORB/ALIKE: features per image")
      ->capture_default_str();
  cmd->add_option("--ratio", o.matcher.ratio, "SIFT/ORB/AKAZE: Lowe's ratio test threshold")
      ->capture_default_str();
  cmd->add_option("--ransac", o.ransac, "Robust estimator: ransac (the paper's) or magsac")
      ->check(CLI::IsMember({"ransac", "magsac"}))
      ->capture_default_str();
  cmd->add_option("--ransac-threshold", o.ransac_threshold, threshold_help);
  cmd->add_option("--seed", o.seed, "Seed of OpenCV's RNG before each estimation")
      ->capture_default_str();
  cmd->add_option("--seeds", o.seeds,
                  "Score each pair's matches with N seeds (--seed, --seed + 1, ...), matching "
                  "once, and report the figures over all of them")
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
  cmd->add_flag("--quiet", flags.quiet, "No progress on stderr");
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

  AddEvalSfmCommand(*eval);
  AddEvalLocalizeCommand(*eval);
  AddEvalRetrievalCommand(*eval);
}

}  // namespace rcm
