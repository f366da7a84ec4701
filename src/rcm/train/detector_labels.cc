#include "rcm/train/detector_labels.h"

#include <cmath>

#include "rcm/util/check.h"

namespace rcm {

namespace F = torch::nn::functional;

void DetectorLabelOptions::Check() const {
  RCM_CHECK(image_sigma >= 0 && window_sigma > 0, "corner smoothing sigmas must be >= 0 and > 0");
  RCM_CHECK(relative_threshold >= 0 && relative_threshold < 1,
            "relative_threshold must be in [0, 1), got ", relative_threshold);
  RCM_CHECK(absolute_threshold >= 0, "absolute_threshold must be >= 0");
  RCM_CHECK(nms_radius >= 0 && border >= 0, "nms_radius and border must be >= 0");
  RCM_CHECK(cell >= 1, "cell must be >= 1, got ", cell);
}

namespace {

// Separable Gaussian blur of [B, C, H, W] with replicate padding.
torch::Tensor Blur(const torch::Tensor& x, double sigma) {
  if (sigma <= 0) return x;
  const int64_t r = static_cast<int64_t>(std::ceil(3 * sigma));
  auto k = torch::arange(-r, r + 1, x.options()).pow(2).div(-2 * sigma * sigma).exp();
  k = k / k.sum();
  const int64_t c = x.size(1);
  const auto kx = k.view({1, 1, 1, 2 * r + 1}).expand({c, 1, 1, 2 * r + 1});
  const auto ky = k.view({1, 1, 2 * r + 1, 1}).expand({c, 1, 2 * r + 1, 1});
  auto y = F::pad(x, F::PadFuncOptions({r, r, r, r}).mode(torch::kReplicate));
  y = F::conv2d(y, kx, F::Conv2dFuncOptions().groups(c));
  return F::conv2d(y, ky, F::Conv2dFuncOptions().groups(c));
}

}  // namespace

torch::Tensor CornerResponse(const torch::Tensor& images, const DetectorLabelOptions& options) {
  options.Check();
  RCM_CHECK(images.dim() == 4 && images.size(1) == 1, "images must be [B, 1, H, W], got ",
            images.sizes());
  torch::NoGradGuard no_grad;
  const auto img = Blur(images.to(torch::kFloat), options.image_sigma);
  const auto sobel_x =
      torch::tensor({-1.f, 0.f, 1.f, -2.f, 0.f, 2.f, -1.f, 0.f, 1.f}, img.options()).view({1, 1, 3, 3}) /
      8;
  const auto sobel_y = sobel_x.transpose(2, 3);
  const auto padded = F::pad(img, F::PadFuncOptions({1, 1, 1, 1}).mode(torch::kReplicate));
  const auto ix = F::conv2d(padded, sobel_x), iy = F::conv2d(padded, sobel_y);
  const auto t = Blur(torch::cat({ix * ix, iy * iy, ix * iy}, 1), options.window_sigma);
  const auto a = t.select(1, 0), c = t.select(1, 1), b = t.select(1, 2);
  // Smaller eigenvalue of [[a, b], [b, c]].
  return (a + c) / 2 - ((a - c).pow(2) / 4 + b.pow(2)).sqrt();
}

torch::Tensor CornerLabels(const torch::Tensor& images, const DetectorLabelOptions& options,
                           const std::vector<std::pair<int64_t, int64_t>>& valid) {
  options.Check();
  RCM_CHECK(images.dim() == 4 && images.size(1) == 1, "images must be [B, 1, H, W], got ",
            images.sizes());
  const int64_t batch = images.size(0), h = images.size(2), w = images.size(3);
  const int64_t cell = options.cell;
  RCM_CHECK(h % cell == 0 && w % cell == 0, "image size ", h, "x", w, " is not a multiple of ",
            cell);
  RCM_CHECK(valid.empty() || static_cast<int64_t>(valid.size()) == batch, "valid needs ", batch,
            " sizes, got ", valid.size());
  torch::NoGradGuard no_grad;
  auto r = CornerResponse(images, options);  // [B, H, W]
  // Outside the valid region (padding, image border) nothing is a corner.
  auto mask = torch::zeros_like(r, torch::kBool);
  const int64_t e = options.border;
  for (int64_t i = 0; i < batch; ++i) {
    const int64_t vh = valid.empty() ? h : std::min(valid[i].first, h);
    const int64_t vw = valid.empty() ? w : std::min(valid[i].second, w);
    if (vh > 2 * e && vw > 2 * e) {
      mask[i].narrow(0, e, vh - 2 * e).narrow(1, e, vw - 2 * e).fill_(true);
    }
  }
  r = r.masked_fill(~mask, 0);
  const auto peak = std::get<0>(r.flatten(1).max(1)).view({batch, 1, 1});
  const auto threshold = torch::clamp_min(peak * options.relative_threshold,
                                          options.absolute_threshold);
  const int64_t k = 2 * options.nms_radius + 1;
  const auto local_max =
      F::max_pool2d(r.unsqueeze(1), F::MaxPool2dFuncOptions(k).stride(1).padding(options.nms_radius))
          .squeeze(1);
  const auto corners = torch::where((r == local_max) & (r > threshold), r, torch::zeros_like(r));
  // [B, H, W] → [B, cell², H/cell, W/cell], channel 8·row + col (spec §1's unfold).
  const auto cells = corners.view({batch, h / cell, cell, w / cell, cell})
                         .permute({0, 2, 4, 1, 3})
                         .reshape({batch, cell * cell, h / cell, w / cell});
  const auto best = cells.max(1);
  return torch::where(std::get<0>(best) > 0, std::get<1>(best),
                      torch::full_like(std::get<1>(best), cell * cell));
}

}  // namespace rcm
