#include "rcm/model/attention.h"

#include <algorithm>

namespace rcm {

namespace nn = torch::nn;

namespace {
constexpr int64_t kDim = 256;
constexpr int64_t kHeads = 4;
constexpr int64_t kHeadDim = 64;

// [B, N, 256] → [B, 4, N, 64]
torch::Tensor SplitHeads(const torch::Tensor& x) {
  return x.reshape({x.size(0), x.size(1), kHeads, kHeadDim}).transpose(1, 2);
}
// [B, 4, N, 64] → [B, N, 256]
torch::Tensor MergeHeads(const torch::Tensor& x) {
  return x.transpose(1, 2).reshape({x.size(0), x.size(2), kDim});
}
// With bf16 linears and products, q, k and v stay in bf16 from their linear
// to the products (which would round them to bf16 anyway). The messages and
// feed-forward outputs stay bf16 for the same reason (see below).
bool KeepsQkvInBFloat16(const AttentionSettings& s) {
  return s.linear_precision == Precision::kBFloat16 && s.product_precision == Precision::kBFloat16;
}
// [x, m] for the feed-forward. A bf16 message m (a kept bf16 linear result)
// means the feed-forward's first linear runs in bf16 and would round [x, m]
// to bf16: x is rounded here instead, and the concatenation is half the size.
// The float32 residual stream x itself is unchanged (x + a bf16 output is
// computed in float32).
torch::Tensor ConcatForFeedForward(const torch::Tensor& x, const torch::Tensor& m) {
  return torch::cat({x.to(m.scalar_type()), m}, -1);
}
// Zeroes masked tokens of [B, 4, N, 64] (the authors' masking of keys and values).
torch::Tensor ApplyMask(const torch::Tensor& x, const torch::Tensor& mask) {
  if (!mask.defined()) return x;
  return x * mask.view({mask.size(0), 1, mask.size(1), 1}).to(x.dtype());
}
}  // namespace

torch::Tensor NormalizeKeypoints(const torch::Tensor& xy, int64_t height, int64_t width) {
  const double scale = std::max(height, width) / 2.0;
  const auto center = torch::tensor({height / 2.0, width / 2.0}, xy.options());
  return (xy - center) / scale;
}

KeypointEncoderImpl::KeypointEncoderImpl() {
  nn::Sequential seq;
  const int64_t dims[] = {3, 32, 64, 128, 256};
  for (int i = 0; i < 4; ++i) {
    seq->push_back(PointConv(dims[i], dims[i + 1]));
    seq->push_back(ChannelLayerNorm(dims[i + 1]));
    seq->push_back(nn::GELU());
  }
  seq->push_back(PointConv(256, 256));
  encoder = register_module("encoder", seq);
}

torch::Tensor KeypointEncoderImpl::forward(const torch::Tensor& xy, const torch::Tensor& scores,
                                           int64_t height, int64_t width) {
  const auto input = torch::cat({NormalizeKeypoints(xy, height, width), scores.unsqueeze(1)}, 1);
  return encoder->forward(input.t().unsqueeze(0));
}

SelfBlockImpl::SelfBlockImpl() {
  Wqkv = register_module("Wqkv", nn::Linear(kDim, 3 * kDim));
  out_proj = register_module("out_proj", nn::Linear(kDim, kDim));
  ffn = register_module("ffn", FeedForward(2 * kDim, kDim));
}

torch::Tensor SelfBlockImpl::forward(const torch::Tensor& x, const torch::Tensor& mask,
                                     const AttentionSettings& settings,
                                     AttentionWorkspace* workspace) {
  const int64_t b = x.size(0), n = x.size(1);
  const Precision lp = settings.linear_precision;
  BFloat16Cache* cache = workspace != nullptr ? &workspace->weights_bf16 : nullptr;
  const auto qkv = LinearForward(*Wqkv, x, lp, cache, KeepsQkvInBFloat16(settings))
                       .reshape({b, n, kHeads, kHeadDim, 3})
                       .transpose(1, 2);
  const auto q = qkv.select(-1, 0).contiguous();
  const auto k = ApplyMask(qkv.select(-1, 1), mask).contiguous();
  const auto v = ApplyMask(qkv.select(-1, 2), mask).contiguous();
  const auto m =
      LinearForward(*out_proj,
                    MergeHeads(BlockedAttention(q, k, v, 1.0 / 8, settings.block_elements,
                                                workspace, settings.product_precision)),
                    lp, cache, /*keep_bfloat16=*/true);
  return x + FeedForwardForward(*ffn, ConcatForFeedForward(x, m), lp, cache,
                                /*keep_bfloat16=*/true);
}

CrossBlockImpl::CrossBlockImpl() {
  to_qk = register_module("to_qk", nn::Linear(kDim, kDim));
  to_v = register_module("to_v", nn::Linear(kDim, kDim));
  to_out = register_module("to_out", nn::Linear(kDim, kDim));
  ffn = register_module("ffn", FeedForward(2 * kDim, kDim));
}

std::pair<torch::Tensor, torch::Tensor> CrossBlockImpl::forward(
    const torch::Tensor& x0, const torch::Tensor& x1, const torch::Tensor& mask0,
    const torch::Tensor& mask1, const AttentionSettings& settings,
    AttentionWorkspace* workspace) {
  const Precision lp = settings.linear_precision;
  BFloat16Cache* cache = workspace != nullptr ? &workspace->weights_bf16 : nullptr;
  auto linear = [&](nn::Linear& l, const torch::Tensor& x, bool keep_bfloat16) {
    return LinearForward(*l, x, lp, cache, keep_bfloat16);
  };
  auto attend = [&](const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v) {
    return MergeHeads(BlockedAttention(q, k, v, 1.0 / 8, settings.block_elements, workspace,
                                       settings.product_precision));
  };
  const bool keep = KeepsQkvInBFloat16(settings);
  const auto qk0 = SplitHeads(linear(to_qk, x0, keep));
  const auto qk1 = SplitHeads(linear(to_qk, x1, keep));
  const auto v0 = ApplyMask(SplitHeads(linear(to_v, x0, keep)), mask0).contiguous();
  const auto v1 = ApplyMask(SplitHeads(linear(to_v, x1, keep)), mask1).contiguous();
  const auto k0 = ApplyMask(qk0, mask0).contiguous(), k1 = ApplyMask(qk1, mask1).contiguous();
  // m0 = softmax_rows(S)·v1 and m1 = softmax_rows(Sᵀ)·v0 with S = qk0·qk1ᵀ/8.
  const auto m0 = linear(to_out, attend(qk0, k1, v1), true);
  const auto m1 = linear(to_out, attend(qk1, k0, v0), true);
  return {x0 + FeedForwardForward(*ffn, ConcatForFeedForward(x0, m0), lp, cache, true),
          x1 + FeedForwardForward(*ffn, ConcatForFeedForward(x1, m1), lp, cache, true)};
}

AttentionGnnImpl::AttentionGnnImpl() {
  self_layers = register_module("self_layers", nn::ModuleList());
  cross_layers = register_module("cross_layers", nn::ModuleList());
  for (int i = 0; i < kLayers; ++i) {
    self_layers->push_back(SelfBlock());
    cross_layers->push_back(CrossBlock());
  }
}

std::pair<torch::Tensor, torch::Tensor> AttentionGnnImpl::forward(
    const torch::Tensor& desc0, const torch::Tensor& desc1, const torch::Tensor& mask0,
    const torch::Tensor& mask1, const AttentionSettings& settings,
    std::vector<std::pair<torch::Tensor, torch::Tensor>>* all_layers) {
  auto x0 = desc0.transpose(1, 2).contiguous();
  auto x1 = desc1.transpose(1, 2).contiguous();
  for (int i = 0; i < kLayers; ++i) {
    auto self = self_layers->ptr<SelfBlockImpl>(i);
    x0 = self->forward(x0, mask0, settings, &workspace);
    x1 = self->forward(x1, mask1, settings, &workspace);
    std::tie(x0, x1) = cross_layers->ptr<CrossBlockImpl>(i)->forward(x0, x1, mask0, mask1,
                                                                     settings, &workspace);
    if (all_layers != nullptr) all_layers->emplace_back(x0.transpose(1, 2), x1.transpose(1, 2));
  }
  return {x0.transpose(1, 2), x1.transpose(1, 2)};
}

}  // namespace rcm
