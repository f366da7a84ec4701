// Test photos for the pair-source tests: no files, deterministic.
#pragma once

#include <cstdint>
#include <vector>

#include <torch/torch.h>

namespace rcm::testing {

// A smooth random texture [H, W] uint8: noise upsampled and blurred, so that
// bilinear resampling at any scale is accurate and a wrong homography shows.
inline torch::Tensor SmoothPhoto(int64_t height, int64_t width, int64_t cell, uint64_t seed) {
  namespace F = torch::nn::functional;
  auto g = at::detail::createCPUGenerator(seed);
  auto noise = torch::rand({1, 1, height / cell + 2, width / cell + 2}, g, torch::kFloat);
  auto img = F::interpolate(noise, F::InterpolateFuncOptions()
                                       .size(std::vector<int64_t>{height, width})
                                       .mode(torch::kBicubic)
                                       .align_corners(true));
  img = (img - img.min()) / (img.max() - img.min());
  return (img[0][0] * 255).round().clamp(0, 255).to(torch::kUInt8);
}

}  // namespace rcm::testing
