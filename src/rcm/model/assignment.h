// Many-to-one coarse matching with a dustbin (spec §7).
#pragma once

#include <torch/torch.h>

#include "rcm/model/layers.h"

namespace rcm {

struct AssignAttnImpl : torch::nn::Module {
  AssignAttnImpl();
  torch::nn::Conv1d proj{nullptr};
  torch::Tensor temp;  // learnable temperature (scalar)
};
TORCH_MODULE(AssignAttn);

struct AssignmentImpl : torch::nn::Module {
  AssignmentImpl();
  // desc0 [B, 256, N], desc1 [B, 256, M], dustbin [1, 256, 1], mask1 [B, M]
  // (true = valid) or undefined, or per source point [B, N, M] (the
  // epipolar-guided pass: the cells each point may take). Returns P
  // [B, N, M+1]: a softmax over the M grid cells and the dustbin (last
  // column) for each source point; the dustbin is always valid.
  torch::Tensor forward(const torch::Tensor& desc0, const torch::Tensor& desc1,
                        const torch::Tensor& dustbin, const torch::Tensor& mask1);
  AssignAttn assign_attn{nullptr};
};
TORCH_MODULE(Assignment);

// Per source point: the best grid cell j (dustbin left out), its probability,
// the dustbin probability and the row sum, each [B, N].
struct AssignmentSummary {
  torch::Tensor best_j, best_p, dustbin_p, row_sum;
};
AssignmentSummary SummarizeAssignment(const torch::Tensor& P);

// The assignment's ratio test (InferenceOptions::peak_ratio) on the source
// points `ids` of one pair's P [N, M+1] (the dustbin last, never a rival),
// whose best cells and probabilities are best_j and best_p [N]: true where
// the strongest cell more than `radius` cells (Chebyshev distance on the
// target grid, grid_w cells a row) from the best holds at most `ratio` of
// the best's probability. [K] booleans for the K ids.
torch::Tensor PassesPeakRatio(const torch::Tensor& P, const torch::Tensor& best_j,
                              const torch::Tensor& best_p, const torch::Tensor& ids,
                              int64_t grid_w, float ratio, int radius);

}  // namespace rcm
