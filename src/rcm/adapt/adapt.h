// `rcm adapt MAP`: the shipped RCM (or RCM-Lite) fitted to a map's own scene
// (issue 48 item 3; docs/localization.md, "rcm adapt"). A map is a
// reconstruction of the place its queries come from, so its cameras
// supervise pairs of its own photos without labels:
//   1. split (map_split.h): a quarter of the map's images held aside; the
//      judging pairs are the map's pairs with a held-aside image;
//   2. supervision: SIFT matched and triangulated at the map's cameras on the
//      other images only (rcm sfm --method sift --poses), whose points give
//      depth pairs (rcm pack --colmap-model, dense depth);
//   3. fine-tuning from the start weights for `minutes` (the shipped
//      recipe's settings, half of the pairs depth pairs, half synthetic
//      homographies of the same photos), then halfway back to the start
//      (WiSE-FT, as the shipped models are made);
//   4. the rule, "localize" (the default since 2026-12-25): the held-aside
//      images localised by rcm localize (its defaults) in the map of the
//      others, with both weights, against their own poses in the map
//      (localization_rule.h: kept when the adapted ones place at least as
//      many and either two more or are closer by a sign test), and only with
//      at least min_held_queries held-aside images (fewer: nothing is
//      trained). "pairs", the first rule: both weights through
//      rcm eval pose on the judging pairs, kept when AUC@10 is at least
//      min_auc10_gain points higher and AUC@5 not lower, with at least
//      min_judging_pairs pairs.
// Kept weights go to AdaptedWeightsPath(MAP, method), which rcm localize
// uses; the work (views, supervision, run, both evaluations, report.json)
// stays in MAP/adapt/.
#pragma once

#include <filesystem>
#include <ostream>
#include <string>

#include <nlohmann/json.hpp>

#include "rcm/adapt/localization_rule.h"
#include "rcm/adapt/map_split.h"
#include "rcm/eval/pose_benchmark.h"
#include "rcm/localization/localization_evaluation.h"
#include "rcm/localization/localizer.h"

namespace rcm {

struct AdaptOptions {
  // The map: an rcm sfm output folder (or a folder holding a COLMAP text
  // model, with map_images).
  std::string map;
  // The folder its image names are relative to; empty: the one rcm sfm
  // recorded (sfm/image_folder.h).
  std::string map_images;
  // rcm or rcm-lite.
  std::string method = "rcm";
  // The weights adapted (and judged against); empty: the shipped ones.
  std::string weights;
  // Fine-tuning time (the budget of step 3; the supervision and the judging
  // come on top: about 1 min, and 2 x 1.5 s per judging pair at 640 px, on
  // this project's 2 cores).
  double minutes = 10;
  // Photo pack of the synthetic homography half (rcm pack); empty: the
  // supervising views, packed into MAP/adapt/.
  std::string photos;
  MapSplitOptions split;
  // Share of the fine-tuned weights in the kept mix (WiSE-FT's alpha): the
  // fine-tuned ones alone were worse on buddha and lund
  // (docs/localization.md), halfway back was better on buddha.
  double alpha = 0.5;
  // Fine-tune with the BatchNorms' running statistics kept (TrainerOptions::
  // freeze_norm_statistics). Off: on buddha's RCM map it was worse (AUC@10
  // 35.5 -> 31.9 against 36.7 without, in 158 steps instead of 242).
  bool freeze_norm_statistics = false;
  // The rule (docs/localization.md, each written before its first run):
  // "localize" (2026-12-25) or "pairs" (2026-12-24).
  std::string rule = "localize";
  // localize: the verdict's bounds and test, and the held-aside images it
  // needs (the sign test cannot pass on fewer than 5 both place).
  LocalizationRuleOptions localization_rule;
  int min_held_queries = 5;
  // pairs: the judging pairs' pose AUC.
  double min_auc10_gain = 2.0;
  int min_judging_pairs = 10;
  // RANSAC seeds of the judging evaluation (as rcm eval pose --seeds).
  int seeds = 5;
  // The judging pairs are matched with their long side at most this (px;
  // 0: the photos' own size): by default the size rcm localize matches at
  // (kRcmLocalizeLongSide), where the weights will be used.
  int judge_long_side = kRcmLocalizeLongSide;
  // Replace an earlier run's MAP/adapt/ and kept weights.
  bool force = false;
  std::string colmap = "colmap";
  // Progress (null: silent).
  std::ostream* progress = nullptr;
  void Check() const;
};

struct AdaptResult {
  std::string start_weights;  // the weights adapted (AdaptOptions::weights resolved)
  std::vector<std::string> supervising, held;
  int judging_pairs = 0;
  int depth_pairs = 0;          // supervised pairs of step 2
  double depth_coverage = 0;    // their mean share of pixels with depth
  int64_t steps = 0;            // fine-tuning updates
  double train_seconds = 0, seconds = 0;
  std::string rule;  // AdaptOptions::rule
  // The localize rule's figures, start and adapted: the held-aside images
  // localised in the map of the others (rcm eval localize's evaluation, in
  // the map's units; its one threshold the placed bound), and the map's
  // camera spacing that scales them.
  double spacing = 0;
  LocalizationEvaluation start_localization, adapted_localization;
  LocalizationVerdict localization_verdict;
  // The pairs rule's figures (rcm eval pose's summary), start and adapted.
  PoseSummary start, adapted;
  bool trained = false;  // false when the held-aside images or judging pairs were too few
  bool kept = false;
  std::string decision;  // the rule's verdict, a sentence
  std::filesystem::path weights;  // AdaptedWeightsPath when kept, else empty
  std::filesystem::path report;   // MAP/adapt/report.json
};

// Throws rcm::Error naming the problem before anything is written: no model
// in `map`, no image folder, a map too small to split, an unknown method,
// missing weights or photos, or an earlier run without `force`.
AdaptResult AdaptToMap(const AdaptOptions& options);

nlohmann::ordered_json ToJson(const AdaptResult& result);

}  // namespace rcm
