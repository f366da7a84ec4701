// Validation of a model in training on real benchmarks, with the code behind
// `rcm eval` (issue 13 item 4): every N steps the homography benchmark on
// HPatches-layout sequences (e.g. ../shared/data/homography/graf) and the
// pose benchmark on a SuperGlue-format pairs file (e.g. strecha_entry_p10),
// logged as CSV columns of `rcm train` and drawn on its loss curve, with the
// OpenCV baselines (ORB, AKAZE, SIFT) measured once at the start, the same
// way, as dashed reference lines: the curve shows when the model passes them.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "rcm/matching/matcher.h"
#include "rcm/train/trainer.h"

namespace rcm {

struct RealDataValidationOptions {
  // Homography sequences (folders of 1.png, k.png, H_1_k); empty: none.
  std::vector<std::filesystem::path> homography_dirs;
  // Pose pairs file and its image root; empty: none.
  std::filesystem::path pose_pairs, pose_images;
  // Run at validation steps that are multiples of this (and at the run's
  // last step); 0: at every validation.
  int64_t every = 0;
  // The matcher as `rcm match` runs it by default (native size, 2048
  // keypoints, threshold 0.2), so that the figures are those users get.
  int max_keypoints = 2048;
  float match_threshold = 0.2f;
  int resize_long_side = 0;
  // Baselines measured at the start and drawn as reference lines
  // ("orb", "akaze", "sift"; empty: none).
  std::vector<std::string> baselines = {"orb", "akaze"};

  void Check() const;
};

// Metric names, per benchmark with its folder's name as label L:
// homography "L_acc1", "L_acc3", "L_acc5" (share of pairs with corner error
// below 1/3/5 px) and "L_matches"; pose "L_auc5", "L_auc10", "L_auc20" (AUC
// as a fraction, not percent) and "L_matches". L_acc3 and L_auc10 are
// plotted. Throws rcm::Error when a folder or file is missing (the checks of
// `rcm eval`).
ValidationExtension RealDataValidation(const RealDataValidationOptions& options,
                                       int64_t last_step);

// The label of a benchmark folder: its name, with characters other than
// letters, digits and '_' as '_' ("strecha_entry_p10").
std::string BenchmarkLabel(const std::filesystem::path& path);

// The figures of one matcher on the configured benchmarks (the metric names
// above); what RealDataValidation logs at each of its steps.
std::map<std::string, double> RealDataMetrics(Matcher& matcher,
                                              const RealDataValidationOptions& options);

}  // namespace rcm
