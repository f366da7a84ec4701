// Fine matching (spec §8): each coarse match is refined to sub-pixel inside a
// w×w window of the target's stride-2 features.
#pragma once

#include <torch/torch.h>

#include "rcm/model/config.h"
#include "rcm/model/layers.h"

namespace rcm {

// Cross attention of the one source vector over the window (4 heads of 16).
struct FineSparseLayerImpl : torch::nn::Module {
  FineSparseLayerImpl();
  // f_s [M, 64], f_t [M, w², 64] → new f_s.
  torch::Tensor forward(const torch::Tensor& f_s, const torch::Tensor& f_t);
  torch::nn::Linear to_qk{nullptr}, to_v{nullptr}, to_out{nullptr};
  torch::nn::Sequential ffn{nullptr};
};
TORCH_MODULE(FineSparseLayer);

// The source vector broadcast over the window, then a 3×3-conv feed-forward.
struct FineDenseLayerImpl : torch::nn::Module {
  FineDenseLayerImpl();
  // f_t [M, w², 64], f_s [M, 64] → new f_t.
  torch::Tensor forward(const torch::Tensor& f_t, const torch::Tensor& f_s, int64_t window);
  torch::nn::Conv1d lin{nullptr};
  torch::nn::Sequential mlp_dense{nullptr};
};
TORCH_MODULE(FineDenseLayer);

struct FineGnnImpl : torch::nn::Module {
  static constexpr int kLayers = 2;
  FineGnnImpl();
  // Both sets updated from each layer's inputs.
  std::pair<torch::Tensor, torch::Tensor> forward(torch::Tensor f_s, torch::Tensor f_t,
                                                  int64_t window);
  torch::nn::ModuleList layers_sparse{nullptr}, layers_dense{nullptr};
};
TORCH_MODULE(FineGnn);

// Windows [M, w², 64] of feat [1, 64, h, w] centred at fine pixels (cy, cx)
// (each [M], int64), row-major, zero outside the map.
torch::Tensor GatherWindows(const torch::Tensor& feat, const torch::Tensor& cy,
                            const torch::Tensor& cx, int64_t window);

// The expected position (x̂, ŷ) in [-1, 1]² and std of the heatmap
// softmax(f_t·f_s / 8) over the window: [M, 3].
torch::Tensor FineExpectation(const torch::Tensor& f_s, const torch::Tensor& f_t, int64_t window);

}  // namespace rcm
