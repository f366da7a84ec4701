#include "rcm/train/matcher_init.h"

#include <regex>

#include "rcm/util/check.h"

namespace rcm {

void MatcherInitOptions::Check() const {
  RCM_CHECK(temperature > 0, "temperature must be > 0, got ", temperature);
  RCM_CHECK(fine_merge_scale > 0, "fine_merge_scale must be > 0, got ", fine_merge_scale);
  if (proj_weight.defined()) {
    const auto w = proj_weight.dim() == 3 ? proj_weight.squeeze(2) : proj_weight;
    RCM_CHECK(w.dim() == 2 && w.size(1) == 256 && w.size(0) >= 1 && w.size(0) <= 256,
              "proj_weight must be [D, 256] or [D, 256, 1] with D <= 256, got ",
              proj_weight.sizes());
  }
}

void InitializeMatcherFromDescriptors(RcmModelImpl& model, const MatcherInitOptions& options) {
  options.Check();
  torch::NoGradGuard no_grad;
  // The residual branches' last layers: attention feed-forwards, the
  // position encoder's output, the fine layers' outputs.
  static const std::regex zeroed(
      R"(gnn\.(self|cross)_layers\.\d+\.ffn\.3\.(weight|bias)|kenc\.encoder\.12\.(weight|bias))"
      R"(|gnn_fine\.layers_sparse\.\d+\.ffn\.3\.(weight|bias))"
      R"(|gnn_fine\.layers_dense\.\d+\.mlp_dense\.3\.(weight|bias)|dustbin)"
      R"(|assign\.assign_attn\.proj\.bias)");
  int64_t zeroed_count = 0;
  for (auto& kv : model.named_parameters()) {
    if (std::regex_match(kv.key(), zeroed)) {
      kv.value().zero_();
      ++zeroed_count;
    }
  }
  // 5 self + 5 cross + kenc + 2 sparse + 2 dense, two tensors each; dustbin; proj bias.
  RCM_CHECK(zeroed_count == 2 * (2 * AttentionGnnImpl::kLayers + 1 + 4) + 2,
            "matcher init: expected to zero ", 2 * (2 * AttentionGnnImpl::kLayers + 1 + 4) + 2,
            " tensors, found ", zeroed_count, " (model layout changed?)");

  auto& proj = model.assign->assign_attn->proj->weight;  // [256, 256, 1]
  proj.zero_();
  if (options.proj_weight.defined()) {
    const auto w = options.proj_weight.dim() == 3 ? options.proj_weight.squeeze(2)
                                                  : options.proj_weight;
    proj.squeeze(2).narrow(0, 0, w.size(0)).copy_(w);
  } else {
    proj.squeeze(2).copy_(torch::eye(256, proj.options()));
  }
  model.assign->assign_attn->temp.fill_(options.temperature);
  model.merge_feat->weight.mul_(options.fine_merge_scale);
  model.merge_feat->bias.mul_(options.fine_merge_scale);
}

}  // namespace rcm
