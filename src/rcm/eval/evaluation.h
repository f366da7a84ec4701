// The whole of `rcm eval homography|pose` as two library calls, so that the
// command line and the Python module (python/) give the same figures and the
// same JSON: matchers built per method, the benchmark run with progress, the
// optional per-pair log (--results/--resume), report folder with plots and
// match pictures, and the summary table and JSON.
#pragma once

#include <ostream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "rcm/matching/matcher.h"

namespace rcm {

// The methods `rcm eval` takes.
const std::vector<std::string>& EvaluationMethods();

// Options of both benchmarks (the flags `rcm eval` shares).
struct EvaluationOptions {
  // Matchers, one row each (duplicates dropped): rcm, rcm-lite, sift, orb,
  // akaze. Empty: {"rcm"}.
  std::vector<std::string> methods;
  // RCM weights: "PATH" for the rcm rows, or "rcm=PATH" / "rcm-lite=PATH";
  // empty: the shipped models.
  std::vector<std::string> weights;
  // Matcher settings shared by the rows (method and weights are set per row).
  MatcherOptions matcher;
  // Robust estimator ("ransac" or "magsac"), its threshold (0: the
  // benchmark's default) and seed (0: matches in the matcher's order).
  std::string ransac = "ransac";
  double ransac_threshold = 0.0;
  int seed = 0;
  // Score each pair's matches with this many seeds (seed, seed + 1, ...),
  // matching each pair once, and report the figures over all of them: the
  // accuracies and AUCs are then those of every pair at every seed (on small
  // benchmarks one seed can move an AUC by several points). >= 1.
  int seeds = 1;
  // Evaluate only the first N pairs (0: all).
  int max_pairs = 0;
  // Summary JSON file (empty: none).
  std::string json;
  // Report folder: summary.json, plots, match pictures, results.jsonl (empty: none).
  std::string report;
  // Match pictures of the first N pairs per method in the report.
  int report_pairs = 3;
  // Per-pair JSONL log (default with a report: REPORT/results.jsonl), and
  // whether to keep it and skip the pairs already in it.
  std::string results;
  bool resume = false;
  // Progress and a summary line of the settings (null: silent).
  std::ostream* progress = nullptr;
};

struct HomographyEvaluationOptions {
  // Sequence folders, or folders of sequence folders.
  std::vector<std::string> dirs;
  // The matcher resizes both images to this long side (0: native size);
  // points and errors stay in the original pixels.
  int resize_long_side = 0;
  EvaluationOptions common;
};

struct PoseEvaluationOptions {
  std::string pairs;       // SuperGlue-format pairs file
  std::string image_root;  // folder the names are relative to
  // Both images resized to this long side, K scaled (0: native size).
  int resize_long_side = 0;
  // Precision: symmetric epipolar error threshold (0: 1e-4, or 5e-4 with scannet).
  double epi_threshold = 0.0;
  bool scannet = false;
  EvaluationOptions common;
};

struct EvaluationResult {
  std::string table;            // one row per method (HomographyTable / PoseTable)
  nlohmann::ordered_json json;  // {method: summary}: what --json writes
  // Lines for the user: failures per method, files written.
  std::vector<std::string> notes;
  int pairs = 0;                // pairs per method
  // Whether every pair of every method failed (nothing was measured).
  bool all_failed = false;
};

// Throw rcm::Error naming the bad option, folder or file before any matching.
EvaluationResult EvaluateHomography(const HomographyEvaluationOptions& options);
EvaluationResult EvaluatePose(const PoseEvaluationOptions& options);

}  // namespace rcm
