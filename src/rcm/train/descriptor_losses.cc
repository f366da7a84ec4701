#include "rcm/train/descriptor_losses.h"

#include "rcm/util/check.h"

namespace rcm {

namespace F = torch::nn::functional;

DistillationLossType ParseDistillationLossType(const std::string& name) {
  if (name == "l2") return DistillationLossType::kSquaredError;
  if (name == "cosine") return DistillationLossType::kCosine;
  RCM_THROW("unknown distillation loss '", name, "' (l2 or cosine)");
}

std::string DistillationLossTypeName(DistillationLossType type) {
  return type == DistillationLossType::kCosine ? "cosine" : "l2";
}

torch::Tensor DescriptorScores(const torch::Tensor& desc0, const torch::Tensor& desc1,
                               double temperature, const torch::Tensor& mask1) {
  RCM_CHECK(desc0.dim() == 2 && desc1.dim() == 2 && desc0.size(0) == desc1.size(0),
            "descriptors must be [C, N] and [C, M], got ", desc0.sizes(), " and ", desc1.sizes());
  RCM_CHECK(temperature > 0, "temperature must be > 0, got ", temperature);
  auto s = torch::matmul(desc0.t(), desc1) / (16.0 * temperature);
  if (mask1.defined()) s = s.masked_fill(mask1.logical_not().unsqueeze(0), -1e4);
  return s;
}

torch::Tensor DualSoftmaxNll(const torch::Tensor& scores, const torch::Tensor& i_ids,
                             const torch::Tensor& j_ids) {
  RCM_CHECK(scores.dim() == 2, "scores must be [N, M], got ", scores.sizes());
  RCM_CHECK(i_ids.sizes() == j_ids.sizes(), "i_ids and j_ids differ in size");
  if (i_ids.numel() == 0 || scores.size(0) == 0) return torch::zeros({0}, scores.options());
  // log of the product of the two softmaxes, only where it is needed: the
  // row and column log-normalisers are [N] and [M].
  const auto row = torch::logsumexp(scores, 1);  // [N]
  const auto col = torch::logsumexp(scores, 0);  // [M]
  const auto s = scores.index({i_ids, j_ids});
  return -(2 * s - row.index_select(0, i_ids) - col.index_select(0, j_ids));
}

torch::Tensor TeacherDescriptorsAt(const torch::Tensor& teacher, const torch::Tensor& points,
                                   int64_t window) {
  RCM_CHECK(teacher.dim() == 4 && teacher.size(0) == 1, "teacher map must be [1, D, H, W], got ",
            teacher.sizes());
  RCM_CHECK(points.dim() == 2 && points.size(1) == 2, "points must be [K, 2], got ",
            points.sizes());
  RCM_CHECK(window >= 1 && window % 2 == 0, "window must be even and >= 2, got ", window);
  torch::NoGradGuard no_grad;
  const int64_t h = teacher.size(2), w = teacher.size(3);
  // Box sums from an integral image: any window, exact clipping at the border.
  auto t = teacher[0].to(torch::kDouble);  // [D, H, W]
  auto integral = torch::zeros({t.size(0), h + 1, w + 1}, t.options());
  integral.narrow(1, 1, h).narrow(2, 1, w).copy_(t.cumsum(1).cumsum(2));
  const auto xy = points.round().to(torch::kLong);
  const auto x = xy.select(1, 0), y = xy.select(1, 1);
  const int64_t half = window / 2;
  const auto x0 = (x - half).clamp(0, w), x1 = (x + half).clamp(0, w);
  const auto y0 = (y - half).clamp(0, h), y1 = (y + half).clamp(0, h);
  auto at = [&](const torch::Tensor& yy, const torch::Tensor& xx) {
    return integral.index({torch::indexing::Slice(), yy, xx});  // [D, K]
  };
  const auto sum = at(y1, x1) - at(y0, x1) - at(y1, x0) + at(y0, x0);
  const auto area = ((x1 - x0) * (y1 - y0)).clamp_min(1).to(torch::kDouble);
  const auto mean = (sum / area.unsqueeze(0)).to(teacher.dtype());
  return F::normalize(mean, F::NormalizeFuncOptions().dim(0));
}

torch::Tensor DistillationErrors(const torch::Tensor& mapped, const torch::Tensor& teacher,
                                 DistillationLossType type) {
  RCM_CHECK(mapped.sizes() == teacher.sizes() && mapped.dim() == 2,
            "mapped and teacher descriptors must both be [D, K], got ", mapped.sizes(), " and ",
            teacher.sizes());
  if (type == DistillationLossType::kCosine) {
    return 1 - F::cosine_similarity(mapped, teacher, F::CosineSimilarityFuncOptions().dim(0));
  }
  return (mapped - teacher).square().sum(0);
}

namespace {

// Counts the matches (source i, column j) of `matched` [N] bool, best [N].
DescriptorMatchStats Count(const torch::Tensor& matched, const torch::Tensor& best,
                           const DescriptorCells& gt) {
  DescriptorMatchStats st;
  const auto cell = gt.cells.to(best.device()).index_select(0, best);
  const auto label = gt.labels.to(best.device());
  const auto has = matched & (label >= 0);
  const auto dx = (cell % gt.cols - label % gt.cols).abs();
  const auto dy = (cell.div(gt.cols, "floor") - label.div(gt.cols, "floor")).abs();
  st.matches = matched.sum().item<int64_t>();
  st.correct = (has & (cell == label)).sum().item<int64_t>();
  st.near = (has & (dx <= 1) & (dy <= 1)).sum().item<int64_t>();
  return st;
}

}  // namespace

DescriptorMatchStats MutualNearestStats(const torch::Tensor& desc0, const torch::Tensor& desc1,
                                        const DescriptorCells& gt) {
  torch::NoGradGuard no_grad;
  DescriptorMatchStats st;
  if (desc0.size(1) == 0 || desc1.size(1) == 0) return st;
  const auto s = torch::matmul(desc0.t(), desc1);
  const auto best1 = s.argmax(1);  // [N]
  const auto best0 = s.argmax(0);  // [M]
  const auto i = torch::arange(s.size(0), best1.options());
  const auto mutual = best0.index_select(0, best1) == i;
  return Count(mutual, best1, gt);
}

DescriptorMatchStats AssignmentStats(const torch::Tensor& desc0, const torch::Tensor& desc1,
                                     const DescriptorCells& gt, double temperature,
                                     double threshold) {
  torch::NoGradGuard no_grad;
  DescriptorMatchStats st;
  if (desc0.size(1) == 0 || desc1.size(1) == 0) return st;
  auto s = DescriptorScores(desc0, desc1, temperature);
  s = torch::cat({s, torch::zeros({s.size(0), 1}, s.options())}, 1);  // the dustbin's score
  const auto p = torch::softmax(s, 1).narrow(1, 0, desc1.size(1));
  const auto best = p.max(1);
  return Count(std::get<0>(best) > threshold, std::get<1>(best), gt);
}

}  // namespace rcm
