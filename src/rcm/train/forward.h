// The network's forward pass as training needs it (rcm-spec.md §3–§9): the
// switcher's probabilities with their gradient, the assignment of every
// attention layer, and the fine stage on a chosen set of coarse matches;
// then the supervision and the losses of a batch of pairs.
//
// In eval mode and with no fine sampling this follows the authors'
// validation path (the loss fixtures'); in training, call model->train()
// and pass a FineSamplingOptions.
#pragma once

#include <optional>
#include <vector>

#include <torch/torch.h>

#include "rcm/model/rcm_model.h"
#include "rcm/train/detector_labels.h"
#include "rcm/train/losses.h"
#include "rcm/train/supervision.h"

namespace rcm {

// The coarse half of one pair's forward pass. Source/target as in PairOutput.
struct CoarsePass {
  bool switched = false;
  torch::Tensor switch_probs;              // [2], differentiable
  torch::Tensor keypoints0, scores0;       // source keypoints [N, 2] and scores [N]
  torch::Tensor keypoints1, scores1;       // target grid points [HW, 2] and scores [HW]
  ImageSize source_size, target_size;      // full (padded) image sizes
  int64_t grid_cols = 0;                   // w_c of the target grid
  std::vector<torch::Tensor> assignments;  // per attention layer: P [N, HW + 1]
  torch::Tensor desc0, desc1;              // after the last layer, [1, 256, N] / [1, 256, HW]
  torch::Tensor feat_f_source, feat_f_target;  // [1, 64, H/2, W/2]
  torch::Tensor i_ids, j_ids, mconf;       // predicted coarse matches (last layer, > threshold)
  // With TrainingForwardOptions::detector_labels: the detector logits
  // [2, 65, H/8, W/8] of (image 0, image 1) in the caller's order, and their
  // corner labels [2, H/8, W/8].
  torch::Tensor detector_logits, detector_labels;
};

struct TrainingForwardOptions {
  // Keypoint selection, thresholds and attention blocking (max_keypoints is
  // 2048 at test, 1024 in the paper's training).
  InferenceOptions inference;
  // When > 0: source keypoint sets with fewer points are topped up to this
  // many with random pixels of score 0 (the paper's training: 1024); drawn
  // with the generator inside the valid region, away from the border.
  int pad_keypoints_to = 0;
  // When set, each pass carries its images' detector logits and corner
  // labels, for the detector loss (LossOptions::detector_weight).
  std::optional<DetectorLabelOptions> detector_labels;

  void Check() const;
};

// Tops the points xy [N, 2] (x, y) up to `count` with random pixels inside
// `valid`, `border` px from its edges (x then y drawn from `generator`): the
// paper's training top-up of the source keypoints. Fewer points than `count`
// are returned unchanged.
torch::Tensor PadPoints(const torch::Tensor& xy, int64_t count, ImageSize valid, int64_t border,
                        at::Generator generator);

// Runs extractor, switcher, branches, attention (keeping every layer) and the
// assignment for a batch of equal-sized image pairs [B, 1, H, W].
// `force_switch[b]`, when set, overrides the switcher's decision for pair b
// (e.g. with the GT scale); `valid0/1` as in RcmModelImpl::Match.
std::vector<CoarsePass> ForwardCoarse(RcmModelImpl& model, const torch::Tensor& images0,
                                      const torch::Tensor& images1,
                                      const TrainingForwardOptions& options,
                                      at::Generator generator,
                                      const std::vector<std::optional<bool>>& force_switch = {},
                                      const std::vector<ImageSize>& valid0 = {},
                                      const std::vector<ImageSize>& valid1 = {});

// The fine stage (§8) on coarse matches (i_ids into the source keypoints,
// j_ids into the target grid): expec_f [M, 3], differentiable.
torch::Tensor ForwardFine(RcmModelImpl& model, const CoarsePass& pass, const torch::Tensor& i_ids,
                          const torch::Tensor& j_ids);

// A pass's coarse matches refined by `expec_f` (ForwardFine's output) and
// checked against the pair's ground truth: the Table 4 precision that
// validation and `rcm ceiling` report.
struct CheckedMatches {
  torch::Tensor source;   // [M, 2] the matches' source keypoints (pass frame)
  torch::Tensor target;   // [M, 2] their refined target points
  torch::Tensor correct;  // [M] bool: the true warp of `source` lies within precision_px of `target`
  torch::Tensor counted;  // [M] bool: has ground truth (depth pairs: valid depth there;
                          // homographies: every match, a warp that leaves the image is wrong)
};
CheckedMatches CheckMatches(const ModelConfig& config, const CoarsePass& pass,
                            const torch::Tensor& expec_f, const PairGeometry& geometry,
                            double precision_px);

// One pair's supervision and predictions, as the losses saw them.
struct PairSupervision {
  PairTargets targets;
  torch::Tensor fine_i_ids, fine_j_ids;  // the matches the fine stage saw
  int64_t fine_num_predicted = 0;        // the first rows of fine_* are predictions
  torch::Tensor expec_f;                 // [M, 3]
  torch::Tensor expec_f_gt;              // [M, 2]
};

struct BatchLosses {
  LossTerms losses;
  std::vector<PairSupervision> pairs;
};

struct BatchLossOptions {
  SupervisionOptions supervision;
  LossOptions loss;
  // When set (training), the fine stage sees the predictions padded with GT
  // matches; unset (validation), only the predictions.
  std::optional<FineSamplingOptions> fine_sampling;

  void Check() const;
};

// Supervision (under NoGradGuard) and losses of a batch whose coarse passes
// have been computed; geometry[b] is pair b's ground truth in the caller's
// frame. Fine loss and switch loss are pooled over the batch like the coarse
// one (all matches / all valid pairs in one mean).
BatchLosses ComputeBatchLosses(RcmModelImpl& model, const std::vector<CoarsePass>& passes,
                               const std::vector<PairGeometry>& geometry,
                               const BatchLossOptions& options, at::Generator generator);

}  // namespace rcm
