// The training losses (rcm-spec.md §9, paper §3.5): coarse focal (or NLL)
// loss on the many-to-one assignment of every attention layer, fine loss
// weighted by the inverse std of the heatmap, switch focal loss. All are
// differentiable with respect to the model outputs (no .item(), no in-place
// ops on tensors that need grad); targets carry no gradient.
#pragma once

#include <vector>

#include <torch/torch.h>

namespace rcm {

enum class CoarseLossType {
  kFocal,  // −α (1 − p)^γ log p
  kNll,    // −log p (the paper's eq. 7–8; focal with α = 1, γ = 0)
};

struct LossOptions {
  // Coarse loss form.
  CoarseLossType coarse_type = CoarseLossType::kFocal;
  // Focal α and γ of the coarse loss (ignored for kNll).
  double focal_alpha = 0.25;
  double focal_gamma = 2.0;
  // Probabilities are clamped to [eps, 1 − eps] before the log (the reference's 1e-6).
  double probability_epsilon = 1e-6;
  // The clamp zeroes the gradient of every coarse row whose target
  // probability is below eps: at a sharp start (rcm/train/matcher_init.h)
  // that is every dustbin row and every wrongly matched one, which then never
  // learn. true takes the coarse loss's log at p itself (floored at 1e-37
  // only against overflow), so such rows keep the gradient α(1 − p); the
  // focal factor still uses the clamped p. false: the reference.
  bool coarse_log_unclamped = false;
  // Weights of the GT-match (pos) and dustbin (neg) means in the coarse loss.
  double coarse_pos_weight = 1.0;
  double coarse_neg_weight = 1.0;
  // Focal γ of the switch loss (no α).
  double switch_gamma = 2.0;
  // Weights of the three terms in the total.
  double coarse_weight = 1.0;
  double fine_weight = 1.0;
  double switch_weight = 1.0;
  // Weight of the detector loss (cross-entropy of the 65-class head against
  // corner labels, rcm/train/detector_labels.h). 0, the paper's setting,
  // leaves the detector to a pre-trained SuperPoint; > 0 trains it, which
  // needs the extractor unfrozen.
  double detector_weight = 0.0;

  void Check() const;
};

// The coarse loss: per layer, the mean over GT-matched source points of the
// focal term of P[i, j_gt] (pos) and the mean over dustbin-labelled points of
// the focal term of P[i, dustbin] (neg); pos and neg are each averaged over
// the layers, and loss = w_pos·pos + w_neg·neg. An empty set contributes 0.
struct CoarseLoss {
  torch::Tensor loss, pos, neg;  // scalars
};

// `assignments[l][b]` is layer l's assignment matrix P [N_b, M_b + 1] of pair b
// (dustbin last), `labels[b]` [N_b] the GT grid index, −1 (dustbin) or −2
// (kIgnoreLabel: unknown, in neither term). All
// GT entries of a batch are pooled before averaging.
CoarseLoss ComputeCoarseLoss(const std::vector<std::vector<torch::Tensor>>& assignments,
                             const std::vector<torch::Tensor>& labels, const LossOptions& options);

// The fine loss on expec_f [M, 3] (x̂, ŷ, std) against expec_f_gt [M, 2]: for
// the matches whose target is inside the window (‖gt‖∞ < 1), the squared
// error weighted by (1/std) / mean(1/std), the mean taken over ALL M matches
// (what the reference does, found from its fixture; the spec leaves it open)
// and without gradient; averaged over those matches. 0 (connected to the
// graph) when none is inside.
torch::Tensor ComputeFineLoss(const torch::Tensor& expec_f, const torch::Tensor& expec_f_gt,
                              const LossOptions& options);

// The switch loss: mean over the pairs with `valid` of −(1 − p_t)^γ log p_t,
// p_t = probs[b, t] for the target class t (spv_scale [B, 2] one-hot, [1, 0]
// = switch); probs [B, 2] from the switcher. `valid` [B] bool or undefined
// (all valid). 0 (connected to the graph) when no pair is valid.
torch::Tensor ComputeSwitchLoss(const torch::Tensor& probs, const torch::Tensor& spv_scale,
                                const torch::Tensor& valid, const LossOptions& options);

// The detector loss: mean cross-entropy over all cells of logits
// [B, 65, h, w] against labels [B, h, w] (0..64; 64 = no keypoint), as
// SuperPoint's detector is trained.
torch::Tensor ComputeDetectorLoss(const torch::Tensor& logits, const torch::Tensor& labels);

// All terms; loss = coarse_weight·loss_c + fine_weight·loss_f +
// switch_weight·loss_s (+ detector_weight·loss_d when loss_d is given).
struct LossTerms {
  torch::Tensor loss, loss_c, loss_c_pos, loss_c_neg, loss_f, loss_s;  // scalars
  torch::Tensor loss_d;  // scalar, or undefined when the detector is not trained
};

LossTerms CombineLosses(const CoarseLoss& coarse, const torch::Tensor& loss_f,
                        const torch::Tensor& loss_s, const LossOptions& options,
                        const torch::Tensor& loss_d = {});

}  // namespace rcm
