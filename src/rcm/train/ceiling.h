// The paper's "raising the ceiling" ablation (Lu & Du, ECCV 2024, §1 and
// Table 4; issue 4 item 7): how many ground-truth coarse matches a pair
// offers under one-to-one vs many-to-one assignment, with and without view
// switching, and what a trained model predicts under those settings.
//
// Ground-truth counts (CountGroundTruthMatches): source keypoints are warped
// into the target's coarse grid with the training supervision (spec §9,
// SupervisePair). A keypoint is a GT match when its warp lands within
// (c/2)·√2 px of a grid point of the target (c = 8 for RCM, 16 for RCM-Lite).
//   - many-to-one: every such keypoint counts (RCM's assignment, spec §7);
//   - one-to-one:  each target grid cell counts at most once (dense
//     one-to-one matchers such as LoFTR): the number of distinct cells hit;
//   - no switch:   the source is image 0, whatever the scales;
//   - switch:      the source is the image with the larger scale (the zoomed-in
//     view), i.e. the GT switch decision.
// The paper reports that many-to-one + switch gives about 260 % of the
// one-to-one, no-switch count.
//
// Model evaluation (EvaluateModelCeiling): the model's predicted coarse
// matches (after the fine stage) and their precision (share within 3 px of
// the GT warp, as Trainer::Validate) with its own many-to-one output or only
// the mutual-best pairs of the last assignment matrix (one-to-one), and with
// the switcher deciding, forced off, or forced to the opposite decision.
//
// LibTorch only (part of rcm_core).
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "rcm/model/config.h"
#include "rcm/model/rcm_model.h"
#include "rcm/train/detector_labels.h"
#include "rcm/train/pair_source.h"
#include "rcm/train/supervision.h"

namespace rcm {

// Where the source keypoints of the GT count come from.
enum class CeilingKeypoints {
  kCorners,  // Shi–Tomasi corners as the detector is trained to output them
             // (CornerLabels: at most one per 8×8 cell), strongest first
  kGrid,     // a regular grid every grid_step px (no detector at all)
  kModel,    // the network's own detector (needs a model)
};

// "corners" / "grid" / "model"; ParseCeilingKeypoints throws rcm::Error otherwise.
std::string CeilingKeypointsName(CeilingKeypoints k);
CeilingKeypoints ParseCeilingKeypoints(const std::string& name);

struct CeilingOptions {
  // Pairs measured; pair k is item k mod size() of the source, drawn with a
  // generator seeded from (seed, k), so runs are reproducible.
  int num_pairs = 200;
  // Seed of the pairs (and of the switch-label sampling).
  uint64_t seed = 0;
  // c: stride of the target grid (8 = RCM, 16 = RCM-Lite).
  int coarse_stride = 8;
  // Source of the keypoints. Default: corners, the points the detector is
  // trained to reproduce (detector_labels.h), so the count does not depend
  // on a (possibly untrained) network; kModel uses the given model's detector.
  CeilingKeypoints keypoints = CeilingKeypoints::kCorners;
  // At most this many keypoints per image (the strongest): the paper's
  // training setting, 1024. Grid points ignore it.
  int max_keypoints = 1024;
  // When > 0: keypoint sets with fewer points are topped up to this many with
  // random pixels (inside the image, `inference.remove_borders` from its
  // edges), as the paper's training does (1024); 0 = off.
  int pad_keypoints_to = 0;
  // kCorners: the corner detector's settings (nms radius 4, border 4, one per
  // 8×8 cell, as the labels the detector learns).
  DetectorLabelOptions corners;
  // kGrid: spacing of the grid in px; points at step/2 + k·step.
  int grid_step = 8;
  // kModel: keypoint threshold, NMS radius, border (max_keypoints above wins).
  InferenceOptions inference;
  // Scale bins by zoom = max(s, 1/s), s the pair's scale change: bin edges in
  // ascending order, all > 1; {2, 4} gives [1, 2), [2, 4), [4, ∞).
  std::vector<double> scale_bin_edges = {2.0, 4.0};

  // Throws rcm::Error naming the first bad field.
  void Check() const;
};

// The two assignment rules and the two source choices of the ablation.
enum CeilingRule : int { kOneToOne = 0, kManyToOne = 1 };
enum CeilingView : int { kSourceImage0 = 0, kSourceLargerScale = 1 };

// GT match counts of one pair.
struct CeilingPair {
  std::string name;
  double scale = 1.0;                // s: content of image 1 appears s× larger than in image 0
  bool scale_known = false;          // s drawn by the pair source (HomographyPairSource); else
                                     // estimated from the switch label's distance ratio
  bool switched = false;             // the larger-scale image is image 1 (s > 1)
  std::optional<bool> switch_label;  // the training switch label (spec §9), when valid
  int64_t keypoints[2] = {0, 0};     // keypoints in image 0 and image 1
  int64_t matches[2][2] = {};        // [CeilingRule][CeilingView]

  double zoom() const { return scale >= 1 ? scale : 1.0 / scale; }
};

// Sums over a set of pairs.
struct CeilingTotals {
  double min_zoom = 1.0, max_zoom = 0.0;  // the bin: min_zoom ≤ zoom < max_zoom (0 = ∞)
  int64_t pairs = 0;
  int64_t matches[2][2] = {};  // [CeilingRule][CeilingView]

  void Add(const CeilingPair& p);
  // Per-pair mean of a setting (0 without pairs).
  double Mean(CeilingRule rule, CeilingView view) const;
  // matches[rule][view] / matches[rule0][view0] (0 when the denominator is 0).
  double Ratio(CeilingRule rule, CeilingView view, CeilingRule rule0 = kOneToOne,
               CeilingView view0 = kSourceImage0) const;
  // "<2×", "2–4×", "≥4×", "all".
  std::string Label() const;
};

struct CeilingCounts {
  CeilingTotals all;
  std::vector<CeilingTotals> bins;  // by zoom, as CeilingOptions::scale_bin_edges
  std::vector<CeilingPair> pairs;   // in order
  int64_t keypoints = 0;            // source keypoints detected, all images
  int64_t switch_label_valid = 0;   // pairs with a valid switch label ...
  int64_t switch_label_agrees = 0;  // ... that agrees with the drawn scale (all of them
                                    // when the source draws none: the label is the truth)
};

// The GT counts of one pair for given keypoints of both images, each image in
// turn the source: many_to_one[from] and one_to_one[from] with image `from`
// as the source and the other image's grid (its size `image_size[1 − from]`
// rounded up to the stride) as the target. `switch_label`: the training
// switch label (unclamped scale d_A / d_B) from the direction with more GT
// pairs. An empty keypoint set counts 0.
struct PairMatchCounts {
  int64_t many_to_one[2] = {0, 0};
  int64_t one_to_one[2] = {0, 0};
  SwitchTargets switch_label;
};
PairMatchCounts CountPairMatches(const PairGeometry& geometry, const torch::Tensor& keypoints0,
                                 const torch::Tensor& keypoints1, ImageSize image0_size,
                                 ImageSize image1_size, int coarse_stride, at::Generator generator);

// Counts GT coarse matches of options.num_pairs pairs of `source` in the four
// settings (see the file comment). `model` is needed for
// CeilingKeypoints::kModel and ignored otherwise. When `source` is a
// HomographyPairSource the pair's drawn scale decides the switch; otherwise
// the training switch label does (pairs without a valid label keep image 0).
// Throws rcm::Error on bad options, an empty source or kModel without a model.
CeilingCounts CountGroundTruthMatches(const PairSource& source, const CeilingOptions& options,
                                      RcmModelImpl* model = nullptr);

// How the switcher is driven in the model evaluation.
enum CeilingSwitch : int {
  kSwitcherOn = 0,       // the model decides
  kSwitcherOff = 1,      // never switch (source = image 0)
  kSwitcherFlipped = 2,  // the opposite of the model's decision
};
std::string CeilingSwitchName(CeilingSwitch s);  // "on" / "off" / "flipped"

struct ModelCeilingOptions {
  // Pairs evaluated (drawn as in CeilingOptions: pair k from (seed, k), so the
  // same seed gives the same pairs as the GT count).
  int num_pairs = 50;
  uint64_t seed = 0;
  // Keypoints (max_keypoints: the test setting 2048), match threshold (0.2),
  // attention blocking.
  InferenceOptions inference;
  // A match is correct when its target point is within this many px of the
  // GT warp of its source point (Trainer's validation_precision_px).
  double precision_px = 3.0;

  void Check() const;
};

// Predictions of one setting, summed over the pairs.
struct ModelSettingStats {
  int64_t matches = 0;  // predicted matches
  int64_t correct = 0;  // within precision_px of the GT warp

  double Precision() const { return matches > 0 ? static_cast<double>(correct) / matches : 0; }
};

struct ModelCeiling {
  int64_t pairs = 0;
  ModelSettingStats stats[3][2];  // [CeilingSwitch][CeilingRule]
  int64_t switched = 0;           // pairs the model switched
  int64_t switch_right = 0;       // its decision agrees with the larger scale (drawn or label)
  int64_t switch_known = 0;       // pairs where the larger scale is known
  // The same over the pairs whose drawn scale change is 2–6× either way (the
  // switcher's target range, issue 18: at least 85 % right).
  int64_t switch_right_2to6 = 0;
  int64_t switch_known_2to6 = 0;

  double Mean(CeilingSwitch s, CeilingRule r) const {
    return pairs > 0 ? static_cast<double>(stats[s][r].matches) / pairs : 0;
  }
};

// Runs `model` (eval mode, no gradient, on its own device) on
// options.num_pairs pairs of `source`. Per pair, two coarse passes (switched
// and not) cover the three switcher settings; the one-to-one matches are the
// predictions (i, j) whose source point i is also the most probable one of
// column j in the last assignment matrix (mutual best), a subset of the
// many-to-one ones; both go through the fine stage (the same offsets).
ModelCeiling EvaluateModelCeiling(RcmModelImpl& model, const PairSource& source,
                                  const ModelCeilingOptions& options);

}  // namespace rcm
