// Weight-space interpolation of two models of one architecture: each floating
// tensor becomes (1 - alpha) * base + alpha * tuned. Fine-tuning from a
// shipped model gains on the lesson trained and can lose elsewhere; a point on
// the line between the two often keeps most of both (WiSE-FT, Wortsman et al.,
// "Robust fine-tuning of zero-shot models", CVPR 2022). `rcm export
// --interpolate-from` writes such a candidate for the model card's rule.
#pragma once

#include <string>

#include <torch/torch.h>

namespace rcm {

struct WeightInterpolationResult {
  int interpolated = 0;  // floating tensors (parameters and buffers) mixed
  int copied = 0;        // integer buffers (BatchNorm's num_batches_tracked): tuned's kept
};

// tuned <- (1 - alpha) * base + alpha * tuned, in place, for every parameter
// and buffer of `tuned`; alpha 0 gives base, 1 leaves tuned. Throws
// rcm::Error when alpha is outside [0, 1] or not finite, or when the two
// modules differ in a tensor's name, shape or type (LoadStateDict's strict
// checks, naming it and `base_name`), before anything is changed.
WeightInterpolationResult InterpolateWeights(torch::nn::Module& tuned,
                                             const torch::nn::Module& base, double alpha,
                                             const std::string& base_name = "base");

}  // namespace rcm
