// Small building blocks shared by the model parts, under the authors'
// parameter names.
#pragma once

#include <torch/torch.h>

namespace rcm {

// LayerNorm over the channel dimension (dim 1) of [B, C, N] or [B, C, H, W]
// tensors; the authors wrap nn.LayerNorm as `.ln`.
struct ChannelLayerNormImpl : torch::nn::Module {
  explicit ChannelLayerNormImpl(int64_t channels);
  torch::Tensor forward(const torch::Tensor& x);
  torch::nn::LayerNorm ln{nullptr};
};
TORCH_MODULE(ChannelLayerNorm);

// Decoder step (spec §2): `up` = [0] bilinear ×2, [1] conv3×3, [2] BatchNorm, [3] ReLU.
struct UpConvImpl : torch::nn::Module {
  UpConvImpl(int64_t in_channels, int64_t out_channels);
  torch::Tensor forward(const torch::Tensor& x);
  torch::nn::Sequential up{nullptr};
};
TORCH_MODULE(UpConv);

// Conv2d with the authors' padding convention (k/2).
torch::nn::Conv2d Conv(int64_t in, int64_t out, int64_t kernel, int64_t groups = 1);
// Per-point linear map over [B, C, N] (Conv1d, kernel 1).
torch::nn::Conv1d PointConv(int64_t in, int64_t out);
// The attention feed-forward: [0] Linear in→in, [1] LayerNorm, [2] GELU, [3] Linear in→out.
torch::nn::Sequential FeedForward(int64_t in, int64_t out);

// Reusable scratch memory for attention scores. Fresh multi-megabyte
// allocations are expensive (every page faults on first touch), so one buffer
// is kept and grown as needed; not shared between concurrent calls.
struct AttentionWorkspace {
  torch::Tensor scores, probs;
  // [rows, cols] views of the two buffers, grown when too small.
  std::pair<torch::Tensor, torch::Tensor> Buffers(int64_t rows, int64_t cols,
                                                  const torch::TensorOptions& options);
};

// softmax(q·kᵀ·scale)·v for q [.., Nq, d], k, v [.., Nk, d], computed per
// head in query blocks of at most `block_elements` scores (exact: softmax rows
// are independent). Keys and values are masked (zeroed) by the caller where
// needed. `workspace` may be null (a temporary buffer is used).
torch::Tensor BlockedAttention(const torch::Tensor& q, const torch::Tensor& k,
                               const torch::Tensor& v, double scale, long block_elements,
                               AttentionWorkspace* workspace = nullptr);

}  // namespace rcm
