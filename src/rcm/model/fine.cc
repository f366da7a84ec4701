#include "rcm/model/fine.h"

namespace rcm {

namespace nn = torch::nn;
namespace F = torch::nn::functional;

namespace {
constexpr int64_t kDim = 64;
constexpr int64_t kHeads = 4;
constexpr int64_t kHeadDim = 16;
}  // namespace

FineSparseLayerImpl::FineSparseLayerImpl() {
  to_qk = register_module("to_qk", nn::Linear(kDim, kDim));
  to_v = register_module("to_v", nn::Linear(kDim, kDim));
  to_out = register_module("to_out", nn::Linear(kDim, kDim));
  ffn = register_module("ffn", FeedForward(2 * kDim, kDim));
}

torch::Tensor FineSparseLayerImpl::forward(const torch::Tensor& f_s, const torch::Tensor& f_t) {
  const int64_t m = f_s.size(0), ww = f_t.size(1);
  // One query per window against w² keys: broadcast products and sums, since
  // batched matrix products of [1, 16]·[16, w²] cost a library call each.
  const auto q = LinearForward(*to_qk, f_s).view({m, 1, kHeads, kHeadDim});   // [M, 1, 4, 16]
  const auto k = LinearForward(*to_qk, f_t).view({m, ww, kHeads, kHeadDim});  // [M, w², 4, 16]
  const auto v = LinearForward(*to_v, f_t).view({m, ww, kHeads, kHeadDim});
  const auto p = torch::softmax((q * k).sum(-1) / 4, 1);      // [M, w², 4]
  const auto a = (p.unsqueeze(-1) * v).sum(1);                // [M, 4, 16]
  const auto msg = LinearForward(*to_out, a.reshape({m, kDim}));
  return f_s + FeedForwardForward(*ffn, torch::cat({f_s, msg}, -1));
}

FineDenseLayerImpl::FineDenseLayerImpl() {
  lin = register_module("lin", PointConv(kDim, kDim));
  mlp_dense =
      register_module("mlp_dense", nn::Sequential(Conv(2 * kDim, kDim, 1), ChannelLayerNorm(kDim),
                                                  nn::GELU(), Conv(kDim, kDim, 3)));
}

torch::Tensor FineDenseLayerImpl::forward(const torch::Tensor& f_t, const torch::Tensor& f_s,
                                          int64_t window) {
  const int64_t m = f_t.size(0);
  // `lin` is a kernel-1 Conv1d on one point per window: a linear map.
  const auto msg = torch::linear(f_s, lin->weight.squeeze(-1), lin->bias);  // [M, 64]
  // The windows stay channels-last ([M, w, w, C] in memory), which is how
  // f_t arrives and what the convolutions run fastest on (3-5× NCHW here
  // for these 9×9 maps); no transposing copies either way.
  const auto t = f_t.reshape({m, window, window, kDim});
  const auto z = torch::cat({t, msg.view({m, 1, 1, kDim}).expand({m, window, window, kDim})}, -1);
  const auto y = mlp_dense->forward(z.permute({0, 3, 1, 2}));  // [M, C, w, w], channels-last
  return (t + y.permute({0, 2, 3, 1})).reshape({m, window * window, kDim});
}

FineGnnImpl::FineGnnImpl() {
  layers_sparse = register_module("layers_sparse", nn::ModuleList());
  layers_dense = register_module("layers_dense", nn::ModuleList());
  for (int i = 0; i < kLayers; ++i) {
    layers_sparse->push_back(FineSparseLayer());
    layers_dense->push_back(FineDenseLayer());
  }
}

std::pair<torch::Tensor, torch::Tensor> FineGnnImpl::forward(torch::Tensor f_s, torch::Tensor f_t,
                                                             int64_t window) {
  for (int i = 0; i < kLayers; ++i) {
    auto s_new = layers_sparse->ptr<FineSparseLayerImpl>(i)->forward(f_s, f_t);
    f_t = layers_dense->ptr<FineDenseLayerImpl>(i)->forward(f_t, f_s, window);
    f_s = std::move(s_new);
  }
  return {f_s, f_t};
}

torch::Tensor GatherWindows(const torch::Tensor& feat, const torch::Tensor& cy,
                            const torch::Tensor& cx, int64_t window) {
  const int64_t p = window / 2;
  const auto padded =
      F::pad(feat.select(0, 0), F::PadFuncOptions({p, p, p, p}));  // [C, h+2p, w+2p]
  const auto offs = torch::arange(window, cy.options());
  // In padded coordinates the window of centre c starts at c (c - p + p).
  const auto ys = (cy.view({-1, 1, 1}) + offs.view({1, -1, 1})).expand({-1, window, window});
  const auto xs = (cx.view({-1, 1, 1}) + offs.view({1, 1, -1})).expand({-1, window, window});
  const auto w = padded.index({torch::indexing::Slice(), ys, xs});  // [C, M, w, w]
  return w.permute({1, 2, 3, 0}).reshape({cy.size(0), window * window, feat.size(1)});
}

torch::Tensor FineExpectation(const torch::Tensor& f_s, const torch::Tensor& f_t, int64_t window) {
  // The heatmap in float32 whatever the features' type (bf16 under the
  // trainer's autocast): its moments are the fine loss's targets.
  const auto h = torch::softmax((f_t * f_s.unsqueeze(1)).sum(-1) / 8, -1, torch::kFloat);  // [M, w²]
  const auto lin = torch::linspace(-1, 1, window, h.options());
  const auto gx = lin.view({1, -1}).expand({window, window}).reshape({-1});
  const auto gy = lin.view({-1, 1}).expand({window, window}).reshape({-1});
  const auto ex = (h * gx).sum(-1), ey = (h * gy).sum(-1);
  const auto vx = (h * gx * gx).sum(-1) - ex * ex;
  const auto vy = (h * gy * gy).sum(-1) - ey * ey;
  const auto std = vx.clamp_min(1e-10).sqrt() + vy.clamp_min(1e-10).sqrt();
  return torch::stack({ex, ey, std}, 1);
}

}  // namespace rcm
