#include "rcm/train/losses.h"

#include "rcm/util/check.h"

namespace rcm {

namespace {

// −α (1 − p)^γ log p with p clamped to [eps, 1 − eps]; with log_unclamped
// the log (and its gradient) is taken at p, floored only where 1/p overflows.
torch::Tensor Focal(const torch::Tensor& p, double alpha, double gamma, double eps,
                    bool log_unclamped = false) {
  const auto q = p.clamp(eps, 1 - eps);
  auto loss = log_unclamped ? -torch::log(p.clamp(1e-37, 1 - eps)) : -torch::log(q);
  if (gamma != 0) loss = loss * torch::pow(1 - q, gamma);
  return alpha == 1 ? loss : loss * alpha;
}

}  // namespace

void LossOptions::Check() const {
  RCM_CHECK(focal_alpha > 0, "focal_alpha must be positive, got ", focal_alpha);
  RCM_CHECK(focal_gamma >= 0, "focal_gamma must be >= 0, got ", focal_gamma);
  RCM_CHECK(probability_epsilon > 0 && probability_epsilon < 0.5,
            "probability_epsilon must be in (0, 0.5), got ", probability_epsilon);
  RCM_CHECK(coarse_pos_weight >= 0 && coarse_neg_weight >= 0, "coarse weights must be >= 0");
  RCM_CHECK(switch_gamma >= 0, "switch_gamma must be >= 0, got ", switch_gamma);
  RCM_CHECK(coarse_weight >= 0 && fine_weight >= 0 && switch_weight >= 0 && detector_weight >= 0,
            "loss weights must be >= 0");
}

CoarseLoss ComputeCoarseLoss(const std::vector<std::vector<torch::Tensor>>& assignments,
                             const std::vector<torch::Tensor>& labels,
                             const LossOptions& options) {
  options.Check();
  RCM_CHECK(!assignments.empty(), "no assignment layers");
  const double alpha = options.coarse_type == CoarseLossType::kFocal ? options.focal_alpha : 1.0;
  const double gamma = options.coarse_type == CoarseLossType::kFocal ? options.focal_gamma : 0.0;

  // Per pair: the column of each row's target (its GT cell or the dustbin)
  // and which rows are GT matches; the same for every layer.
  std::vector<torch::Tensor> columns, positive, negative;
  for (size_t b = 0; b < labels.size(); ++b) {
    const auto& P = assignments[0].at(b);
    RCM_CHECK(P.dim() == 2, "assignment of pair ", b, " must be [N, M+1], got ", P.sizes());
    RCM_CHECK(labels[b].dim() == 1 && labels[b].size(0) == P.size(0), "labels of pair ", b,
              " must be [", P.size(0), "], got ", labels[b].sizes());
    const int64_t dustbin = P.size(1) - 1;
    const auto l = labels[b].to(P.device(), torch::kLong);
    RCM_CHECK(l.numel() == 0 || l.max().item<int64_t>() < dustbin, "label out of range in pair ",
              b);
    const auto pos = l >= 0;
    positive.push_back(pos);
    negative.push_back(l == -1);  // kIgnoreLabel rows are in neither
    columns.push_back(torch::where(pos, l, torch::full_like(l, dustbin)).unsqueeze(1));
  }

  // Masked means (no host synchronisation): an empty set gives 0.
  const auto pos_mask = torch::cat(positive).to(assignments[0][0].scalar_type());
  const auto neg_mask = torch::cat(negative).to(assignments[0][0].scalar_type());
  const auto num_pos = pos_mask.sum().clamp_min(1), num_neg = neg_mask.sum().clamp_min(1);
  std::vector<torch::Tensor> pos_terms, neg_terms;
  for (size_t layer = 0; layer < assignments.size(); ++layer) {
    RCM_CHECK(assignments[layer].size() == labels.size(), "layer ", layer, " has ",
              assignments[layer].size(), " pairs, labels have ", labels.size());
    std::vector<torch::Tensor> target_p;
    for (size_t b = 0; b < labels.size(); ++b) {
      const auto& P = assignments[layer][b];
      RCM_CHECK(P.sizes() == assignments[0][b].sizes(), "layer ", layer, " pair ", b,
                " has shape ", P.sizes(), ", layer 0 ", assignments[0][b].sizes());
      target_p.push_back(P.gather(1, columns[b]).squeeze(1));  // [N_b]
    }
    const auto f = Focal(torch::cat(target_p), alpha, gamma, options.probability_epsilon,
                         options.coarse_log_unclamped);
    pos_terms.push_back((f * pos_mask).sum() / num_pos);
    neg_terms.push_back((f * neg_mask).sum() / num_neg);
  }
  CoarseLoss out;
  out.pos = torch::stack(pos_terms).mean();
  out.neg = torch::stack(neg_terms).mean();
  out.loss = out.pos * options.coarse_pos_weight + out.neg * options.coarse_neg_weight;
  return out;
}

torch::Tensor ComputeFineLoss(const torch::Tensor& expec_f, const torch::Tensor& expec_f_gt,
                              const LossOptions& options) {
  options.Check();
  RCM_CHECK(expec_f.dim() == 2 && expec_f.size(1) == 3, "expec_f must be [M, 3], got ",
            expec_f.sizes());
  RCM_CHECK(expec_f_gt.dim() == 2 && expec_f_gt.size(1) == 2 &&
                expec_f_gt.size(0) == expec_f.size(0),
            "expec_f_gt must be [", expec_f.size(0), ", 2], got ", expec_f_gt.sizes());
  if (expec_f.size(0) == 0) return expec_f.sum() * 0;
  const auto xy = expec_f.narrow(1, 0, 2);
  const auto gt = expec_f_gt.to(expec_f.options()).detach();
  const auto inside = std::get<0>(gt.abs().max(1)) < 1;
  // Outside the window the target is the prediction itself (zero error and
  // gradient, also where the GT is not finite); masked means, no host sync.
  const auto target = torch::where(inside.unsqueeze(1), gt, xy.detach());
  const auto inside_f = inside.to(expec_f.scalar_type());
  const auto inverse_std = 1 / expec_f.select(1, 2).detach().clamp_min(1e-10);
  const auto weight = inverse_std / inverse_std.mean() * inside_f;
  const auto err = (xy - target).pow(2).sum(1);
  return (weight * err).sum() / inside_f.sum().clamp_min(1);
}

torch::Tensor ComputeSwitchLoss(const torch::Tensor& probs, const torch::Tensor& spv_scale,
                                const torch::Tensor& valid, const LossOptions& options) {
  options.Check();
  RCM_CHECK(probs.dim() == 2 && probs.size(1) == 2, "switch probabilities must be [B, 2], got ",
            probs.sizes());
  RCM_CHECK(spv_scale.sizes() == probs.sizes(), "spv_scale must be ", probs.sizes(), ", got ",
            spv_scale.sizes());
  const auto target = spv_scale.to(probs.options()).detach();
  const auto p = (probs * target).sum(1);  // probability of the target class
  auto loss = Focal(p, 1.0, options.switch_gamma, options.probability_epsilon);
  if (valid.defined()) {
    RCM_CHECK(valid.dim() == 1 && valid.size(0) == probs.size(0), "valid must be [B]");
    const auto v = valid.to(probs.device(), probs.scalar_type());
    return (loss * v).sum() / v.sum().clamp_min(1);
  }
  return loss.mean();
}

torch::Tensor ComputeDetectorLoss(const torch::Tensor& logits, const torch::Tensor& labels) {
  RCM_CHECK(logits.dim() == 4 && labels.dim() == 3 && logits.size(0) == labels.size(0) &&
                logits.size(2) == labels.size(1) && logits.size(3) == labels.size(2),
            "detector logits [B, C, h, w] and labels [B, h, w] disagree: ", logits.sizes(), " and ",
            labels.sizes());
  return torch::nn::functional::cross_entropy(logits, labels.to(torch::kLong));
}

LossTerms CombineLosses(const CoarseLoss& coarse, const torch::Tensor& loss_f,
                        const torch::Tensor& loss_s, const LossOptions& options,
                        const torch::Tensor& loss_d) {
  options.Check();
  LossTerms t;
  t.loss_c = coarse.loss;
  t.loss_c_pos = coarse.pos;
  t.loss_c_neg = coarse.neg;
  t.loss_f = loss_f;
  t.loss_s = loss_s;
  t.loss = coarse.loss * options.coarse_weight + loss_f * options.fine_weight +
           loss_s * options.switch_weight;
  if (loss_d.defined()) {
    t.loss_d = loss_d;
    t.loss = t.loss + loss_d * options.detector_weight;
  }
  return t;
}

}  // namespace rcm
