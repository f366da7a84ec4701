#include "rcm/model/assignment.h"

#include "rcm/util/check.h"

namespace rcm {

AssignAttnImpl::AssignAttnImpl() {
  proj = register_module("proj", PointConv(256, 256));
  temp = register_parameter("temp", torch::ones({}));
}

AssignmentImpl::AssignmentImpl() { assign_attn = register_module("assign_attn", AssignAttn()); }

torch::Tensor AssignmentImpl::forward(const torch::Tensor& desc0, const torch::Tensor& desc1,
                                      const torch::Tensor& dustbin, const torch::Tensor& mask1) {
  const auto d = torch::cat({desc1, dustbin.expand({desc1.size(0), -1, -1})}, 2);
  auto proj = assign_attn->proj;
  auto s = BatchedMatmul(proj(desc0).transpose(1, 2), proj(d));
  // In place when no gradient is needed: the [N, M+1] matrix is the largest
  // tensor of the matching stage.
  const bool in_place = !torch::GradMode::is_enabled();
  s = in_place ? s.div_(16).div_(assign_attn->temp) : s / 16 / assign_attn->temp;
  if (mask1.defined()) {
    // Padding cells can never be chosen (the dustbin column stays valid).
    auto ones_shape = mask1.sizes().vec();
    ones_shape.back() = 1;
    const auto valid = torch::cat({mask1, torch::ones(ones_shape, mask1.options())}, -1);
    const auto invalid = mask1.dim() == 2 ? valid.logical_not().unsqueeze(1) : valid.logical_not();
    s = in_place ? s.masked_fill_(invalid, -1e4) : s.masked_fill(invalid, -1e4);
  }
  // Probabilities in float32 even from bf16 scores (the trainer's autocast):
  // the coarse loss takes their logs.
  return torch::softmax(s, -1, torch::kFloat);
}

AssignmentSummary SummarizeAssignment(const torch::Tensor& P) {
  const int64_t m = P.size(-1) - 1;
  auto best = P.narrow(-1, 0, m).max(-1);
  return {std::get<1>(best), std::get<0>(best), P.select(-1, m), P.sum(-1)};
}

torch::Tensor PassesPeakRatio(const torch::Tensor& P, const torch::Tensor& best_j,
                              const torch::Tensor& best_p, const torch::Tensor& ids,
                              int64_t grid_w, float ratio, int radius) {
  const int64_t m = P.size(1) - 1;
  RCM_CHECK(grid_w > 0 && m % grid_w == 0, "PassesPeakRatio: ", m, " cells are not rows of ",
            grid_w);
  const int64_t grid_h = m / grid_w;
  // The neighbourhood by row and by column ([K, H] and [K, W]), then their
  // product: one byte per cell and point, not an index per cell and point
  // (at 1024 px K x M is 2048 x 12288).
  const auto best = best_j.index({ids}).unsqueeze(1);  // [K, 1]
  const auto xs = torch::arange(grid_w, best.options()).unsqueeze(0);
  const auto ys = torch::arange(grid_h, best.options()).unsqueeze(0);
  const auto near_x = (xs - best.remainder(grid_w)).abs().le(radius);
  const auto near_y = (ys - best.div(grid_w, "floor")).abs().le(radius);
  const auto near = near_y.unsqueeze(2).logical_and(near_x.unsqueeze(1)).reshape({best.size(0), m});
  // P.index copies the rows, so they may be cleared in place.
  const auto rival = P.index({ids}).narrow(1, 0, m).masked_fill_(near, 0).amax(1);
  return rival.le(best_p.index({ids}) * ratio);
}

}  // namespace rcm
