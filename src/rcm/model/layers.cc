#include "rcm/model/layers.h"

#include <algorithm>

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

torch::Tensor BlockedAttention(const torch::Tensor& q, const torch::Tensor& k,
                               const torch::Tensor& v, double scale, long block_elements) {
  const int64_t nq = q.size(-2);
  const int64_t nk = k.size(-2);
  const int64_t batch_heads = q.numel() / std::max<int64_t>(1, nq * q.size(-1));
  const auto kt = k.transpose(-1, -2);
  const int64_t per_row = std::max<int64_t>(1, nk * batch_heads);
  const int64_t rows = block_elements <= 0 ? nq : std::max<int64_t>(1, block_elements / per_row);
  if (rows >= nq) return torch::softmax(torch::matmul(q, kt) * scale, -1).matmul(v);
  std::vector<torch::Tensor> out;
  for (int64_t start = 0; start < nq; start += rows) {
    const auto qb = q.narrow(-2, start, std::min(rows, nq - start));
    out.push_back(torch::softmax(torch::matmul(qb, kt) * scale, -1).matmul(v));
  }
  return torch::cat(out, -2);
}

}  // namespace rcm
