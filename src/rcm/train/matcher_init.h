// A matcher that matches before it has seen a pair (issue 18, item 3): after
// the descriptor stage (rcm/train/descriptor_trainer.h), the coarse matcher
// starts as the identity on those descriptors, so the assignment of the
// untrained attention stack is the one the descriptor stage measured.
//
//   - every attention layer's feed-forward output layer (`ffn.3`) and the
//     position encoder's last layer (`kenc.encoder.12`) start at zero: each
//     residual layer, and the `desc += kenc(...)` step, is the identity;
//   - the assignment's `proj` starts as the identity, or, after distillation,
//     as the distillation map (its D outputs first, the rest zero), its bias
//     at zero; the dustbin vector at zero (its score is then 0, a fixed
//     threshold for the cells' scores); `temp` at the chosen temperature;
//   - the fine stage starts at the window's centre: its layers' output
//     layers at zero and merge_feat scaled down, so that the heatmap is
//     nearly uniform (its expectation the centre) but still has a gradient.
// Every parameter keeps its name; the result is an ordinary RCM model.
#pragma once

#include <torch/torch.h>

#include "rcm/model/rcm_model.h"

namespace rcm {

struct MatcherInitOptions {
  // The assignment's temperature (spec §7's `temp`).
  double temperature = 0.1;
  // The assignment's proj: empty for the identity, else a [D, 256] or
  // [D, 256, 1] map (D ≤ 256) taken as proj's first D output rows.
  torch::Tensor proj_weight;
  // merge_feat's weights are multiplied by this (the fine heatmap's logits
  // then shrink by its square).
  double fine_merge_scale = 0.1;

  void Check() const;
};

// Sets the parameters named above in place (no gradient recorded).
void InitializeMatcherFromDescriptors(RcmModelImpl& model, const MatcherInitOptions& options);

}  // namespace rcm
