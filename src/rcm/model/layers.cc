#include "rcm/model/layers.h"

#include <algorithm>
#include <cmath>

namespace rcm {

namespace nn = torch::nn;

ChannelLayerNormImpl::ChannelLayerNormImpl(int64_t channels) {
  ln = register_module("ln", nn::LayerNorm(nn::LayerNormOptions({channels})));
}

torch::Tensor ChannelLayerNormImpl::forward(const torch::Tensor& x) {
  if (x.dim() == 3) return ln(x.transpose(1, 2)).transpose(1, 2);
  return ln(x.permute({0, 2, 3, 1})).permute({0, 3, 1, 2});
}

UpConvImpl::UpConvImpl(int64_t in_channels, int64_t out_channels) {
  up = register_module(
      "up", nn::Sequential(nn::Upsample(nn::UpsampleOptions()
                                            .scale_factor(std::vector<double>{2.0, 2.0})
                                            .mode(torch::kBilinear)
                                            .align_corners(false)),
                           Conv(in_channels, out_channels, 3), nn::BatchNorm2d(out_channels),
                           nn::ReLU()));
}

torch::Tensor UpConvImpl::forward(const torch::Tensor& x) { return up->forward(x); }

nn::Conv2d Conv(int64_t in, int64_t out, int64_t kernel, int64_t groups) {
  return nn::Conv2d(nn::Conv2dOptions(in, out, kernel).padding(kernel / 2).groups(groups));
}

nn::Conv1d PointConv(int64_t in, int64_t out) { return nn::Conv1d(nn::Conv1dOptions(in, out, 1)); }

nn::Sequential FeedForward(int64_t in, int64_t out) {
  return nn::Sequential(nn::Linear(in, in), nn::LayerNorm(nn::LayerNormOptions({in})), nn::GELU(),
                        nn::Linear(in, out));
}

std::pair<torch::Tensor, torch::Tensor> AttentionWorkspace::Buffers(
    int64_t rows, int64_t cols, const torch::TensorOptions& options) {
  const int64_t n = rows * cols;
  auto fit = [&](torch::Tensor& t) {
    if (!t.defined() || t.numel() < n || t.dtype() != options.dtype() ||
        t.device() != options.device()) {
      t = torch::empty({n}, options);
    }
    return t.narrow(0, 0, n).view({rows, cols});
  };
  return {fit(scores), fit(probs)};
}

torch::Tensor BlockedAttention(const torch::Tensor& q, const torch::Tensor& k,
                               const torch::Tensor& v, double scale, long block_elements,
                               AttentionWorkspace* workspace) {
  const int64_t nq = q.size(-2), nk = k.size(-2), d = q.size(-1), dv = v.size(-1);
  std::vector<int64_t> out_shape(q.sizes().begin(), q.sizes().end());
  out_shape.back() = dv;
  if (nq == 0 || nk == 0) return torch::zeros(out_shape, q.options());
  // Autograd needs the plain expression (the in-place softmax below is not
  // differentiable); training sizes are small enough for it.
  if (torch::GradMode::is_enabled() &&
      (q.requires_grad() || k.requires_grad() || v.requires_grad())) {
    // (The power-of-two scale on q is exact and spares a score-sized product.)
    return torch::softmax(torch::matmul(q * scale, k.transpose(-1, -2)), -1).matmul(v);
  }
  // A power-of-two scale is exact on either side of the product, so it is
  // applied to q (small) rather than to the scores (large).
  int exponent = 0;
  const bool scale_q = std::frexp(scale, &exponent) == 0.5;
  const auto q3 = (scale_q ? q * scale : q).reshape({-1, nq, d}).contiguous();
  const auto k3 = k.reshape({-1, nk, d}).contiguous();
  const auto v3 = v.reshape({-1, nk, dv}).contiguous();
  const int64_t heads = q3.size(0);
  auto out = torch::empty({heads, nq, dv}, q.options());
  const int64_t rows =
      block_elements <= 0 ? nq : std::min(nq, std::max<int64_t>(1, block_elements / nk));
  AttentionWorkspace local;
  AttentionWorkspace& ws = workspace != nullptr ? *workspace : local;
  const auto buffers = ws.Buffers(rows, nk, q.options());
  for (int64_t h = 0; h < heads; ++h) {
    const auto kt = k3[h].t();
    for (int64_t start = 0; start < nq; start += rows) {
      const int64_t n = std::min(rows, nq - start);
      auto s = buffers.first.narrow(0, 0, n);
      auto p = buffers.second.narrow(0, 0, n);
      torch::mm_out(s, q3[h].narrow(0, start, n), kt);
      if (!scale_q) s.mul_(scale);
      // LibTorch's row softmax works row by row in cache: one pass over s.
      at::_softmax_out(p, s, 1, false);
      auto o = out[h].narrow(0, start, n);
      torch::mm_out(o, p, v3[h]);
    }
  }
  return out.view(out_shape);
}

}  // namespace rcm
