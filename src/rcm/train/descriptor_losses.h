// Losses of the descriptor stage (issue 18, "descriptors first"): the
// pre-attention descriptors — desc0 at the source keypoints (spec §4) and
// desc1 at every target grid cell (§5) — get a loss of their own, so that the
// descriptor head and the decoder learn directly instead of only through five
// attention layers and the assignment.
//
// (a) Ground truth: LoFTR's dual-softmax NLL, applied to the descriptors
//     themselves, on the pairs' true cells.
// (b) Distillation: a learned linear map to a teacher's channels (ALIKE, 128)
//     regresses the teacher's unit-length descriptors at the same places.
//
// The similarity is the assignment's own (§7) with proj = identity:
// S = desc0ᵀ·desc1 / 16 / τ. So a model whose attention layers are the
// identity (rcm/train/matcher_init.h) computes, at its first step, the very
// scores this stage trained.
#pragma once

#include <torch/torch.h>

namespace rcm {

// How the distilled descriptors are compared with the teacher's.
enum class DistillationLossType {
  // ‖m − t‖² summed over channels: t has unit length, so this also pulls the
  // mapped descriptor m to unit length (the default).
  kSquaredError,
  // 1 − cos(m, t): direction only.
  kCosine,
};

// "l2" / "cosine"; throws rcm::Error on anything else.
DistillationLossType ParseDistillationLossType(const std::string& name);
std::string DistillationLossTypeName(DistillationLossType type);

// Dual-softmax scores of one pair: S [N, M] = desc0ᵀ·desc1 / 16 / temperature,
// desc0 [C, N], desc1 [C, M]; 16 is the assignment's constant (√256, §7),
// kept for any C so that mapped descriptors score as proj(·) would. `mask1` [M] bool (true = a real cell) or
// undefined; masked cells get −1e4.
torch::Tensor DescriptorScores(const torch::Tensor& desc0, const torch::Tensor& desc1,
                               double temperature, const torch::Tensor& mask1 = {});

// (a) The negative log-likelihood −log(softmax_rows(S) · softmax_cols(S))[i, j]
// of every GT match (i_ids [G] into the source points, j_ids [G] into the
// cells; several i may share one j), as a [G] tensor (the caller pools the
// batch and takes the mean). Empty GT gives an empty tensor.
torch::Tensor DualSoftmaxNll(const torch::Tensor& scores, const torch::Tensor& i_ids,
                             const torch::Tensor& j_ids);

// The teacher's descriptors where the student's are: `teacher` [1, D, H, W]
// (a dense, normalised descriptor map at full resolution) averaged over a
// window × window box around each point (x, y) [K, 2] (integer pixels;
// the box [x − w/2, x + w/2) clipped to the image, so a grid point (c·X, c·Y)
// gets the mean over the cell that the coarse GT assigns to it: the points
// that round to it), then L2-normalised: [D, K]. No gradient.
torch::Tensor TeacherDescriptorsAt(const torch::Tensor& teacher, const torch::Tensor& points,
                                   int64_t window);

// (b) Per point: the distillation error of the mapped student descriptors
// `mapped` [D, K] against the unit teacher vectors `teacher` [D, K] ([K]).
torch::Tensor DistillationErrors(const torch::Tensor& mapped, const torch::Tensor& teacher,
                                 DistillationLossType type);

// Matching on a pair's descriptors, for logging and for choosing the
// assignment's temperature. `cells` says which grid cell each column of
// desc1 is (index Y·cols + X into the target grid; e.g. arange(M)), `labels`
// [N] is the coarse GT (grid index or −1).
struct DescriptorCells {
  torch::Tensor cells;   // [M] int64
  torch::Tensor labels;  // [N] int64
  int64_t cols = 0;      // grid columns
};
struct DescriptorMatchStats {
  int64_t matches = 0;  // matches made
  int64_t correct = 0;  // of them, with the GT cell
  int64_t near = 0;     // of them, within one cell of it (8-neighbourhood included)
};

// Mutual nearest neighbours on desc0ᵀ·desc1 (desc0 [C, N], desc1 [C, M]).
DescriptorMatchStats MutualNearestStats(const torch::Tensor& desc0, const torch::Tensor& desc1,
                                        const DescriptorCells& gt);

// The RCM way (spec §7 with proj = identity and a zero dustbin vector, whose
// score is 0): a softmax per source point over the M cells and the dustbin at
// `temperature`; a match when the best cell's probability > threshold.
DescriptorMatchStats AssignmentStats(const torch::Tensor& desc0, const torch::Tensor& desc1,
                                     const DescriptorCells& gt, double temperature,
                                     double threshold);

}  // namespace rcm
