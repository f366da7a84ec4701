// Position encoder and the 5 self/cross attention layers (spec §6).
#pragma once

#include <torch/torch.h>

#include "rcm/model/config.h"
#include "rcm/model/layers.h"

namespace rcm {

// Normalised keypoint coordinates for the position encoder, [N, 2] → [N, 2].
// The authors' code centres x on H/2 and y on W/2 (their size tensor is
// (H, W)); the parity fixtures follow it, so this does too.
torch::Tensor NormalizeKeypoints(const torch::Tensor& xy, int64_t height, int64_t width);

// kenc: MLP over (x_n, y_n, score) per point → 256 channels.
struct KeypointEncoderImpl : torch::nn::Module {
  KeypointEncoderImpl();
  // xy [N, 2] in pixels of an image of the given size, scores [N] → [1, 256, N].
  torch::Tensor forward(const torch::Tensor& xy, const torch::Tensor& scores, int64_t height,
                        int64_t width);
  torch::nn::Sequential encoder{nullptr};
};
TORCH_MODULE(KeypointEncoder);

// Self attention: 4 heads of 64, fused q/k/v projection (index h·192 + d·3 + k).
struct SelfBlockImpl : torch::nn::Module {
  SelfBlockImpl();
  // x [B, N, 256]; mask [B, N] bool (true = valid) or undefined.
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& mask,
                        const AttentionSettings& settings, AttentionWorkspace* workspace = nullptr);
  torch::nn::Linear Wqkv{nullptr}, out_proj{nullptr};
  torch::nn::Sequential ffn{nullptr};
};
TORCH_MODULE(SelfBlock);

// Bidirectional cross attention with a shared query/key projection.
struct CrossBlockImpl : torch::nn::Module {
  CrossBlockImpl();
  // Updates both sets from the layer's inputs; masks as in SelfBlock.
  std::pair<torch::Tensor, torch::Tensor> forward(const torch::Tensor& x0, const torch::Tensor& x1,
                                                  const torch::Tensor& mask0,
                                                  const torch::Tensor& mask1,
                                                  const AttentionSettings& settings,
                                                  AttentionWorkspace* workspace = nullptr);
  torch::nn::Linear to_qk{nullptr}, to_v{nullptr}, to_out{nullptr};
  torch::nn::Sequential ffn{nullptr};
};
TORCH_MODULE(CrossBlock);

struct AttentionGnnImpl : torch::nn::Module {
  static constexpr int kLayers = 5;
  AttentionGnnImpl();
  // desc [B, 256, N] in, [B, 256, N] out for each set. `all_layers`, when not
  // null, receives every layer's output pair (training supervises all five).
  std::pair<torch::Tensor, torch::Tensor> forward(
      const torch::Tensor& desc0, const torch::Tensor& desc1, const torch::Tensor& mask0,
      const torch::Tensor& mask1, const AttentionSettings& settings,
      std::vector<std::pair<torch::Tensor, torch::Tensor>>* all_layers = nullptr);
  torch::nn::ModuleList self_layers{nullptr}, cross_layers{nullptr};
  // Scratch for the score blocks and the bf16 weight copies, kept between
  // calls (not thread-safe).
  AttentionWorkspace workspace;
};
TORCH_MODULE(AttentionGnn);

}  // namespace rcm
