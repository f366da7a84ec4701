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
  const auto q = to_qk(f_s).view({m, 1, kHeads, kHeadDim}).transpose(1, 2);   // [M, 4, 1, 16]
  const auto k = to_qk(f_t).view({m, ww, kHeads, kHeadDim}).transpose(1, 2);  // [M, 4, w², 16]
  const auto v = to_v(f_t).view({m, ww, kHeads, kHeadDim}).transpose(1, 2);
  const auto a = torch::softmax(torch::matmul(q, k.transpose(-1, -2)) / 4, -1).matmul(v);
  const auto msg = to_out(a.transpose(1, 2).reshape({m, kDim}));
  return f_s + ffn->forward(torch::cat({f_s, msg}, -1));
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
  const auto msg = lin(f_s.unsqueeze(-1));  // [M, 64, 1]
  const auto t = f_t.transpose(1, 2).reshape({m, kDim, window, window});
  const auto z = torch::cat({t, msg.unsqueeze(-1).expand({m, kDim, window, window})}, 1);
  return (t + mlp_dense->forward(z)).reshape({m, kDim, window * window}).transpose(1, 2);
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
  const auto h = torch::softmax(torch::matmul(f_t, f_s.unsqueeze(-1)).squeeze(-1) / 8, -1);
  const auto lin = torch::linspace(-1, 1, window, f_s.options());
  const auto gx = lin.view({1, -1}).expand({window, window}).reshape({-1});
  const auto gy = lin.view({-1, 1}).expand({window, window}).reshape({-1});
  const auto ex = (h * gx).sum(-1), ey = (h * gy).sum(-1);
  const auto vx = (h * gx * gx).sum(-1) - ex * ex;
  const auto vy = (h * gy * gy).sum(-1) - ey * ey;
  const auto std = vx.clamp_min(1e-10).sqrt() + vy.clamp_min(1e-10).sqrt();
  return torch::stack({ex, ey, std}, 1);
}

}  // namespace rcm
