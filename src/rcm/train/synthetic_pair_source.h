// A PairSource of synthetic pairs for tests and benchmarks: a smooth random
// texture (several octaves of bicubic-upsampled noise) seen in image 0 and,
// through a known homography (scale about the centre, rotation, shift, mild
// perspective), in image 1. Ground truth is exact. Header-only; not a
// training data set (the real one is HomographyPairSource over photos).
#pragma once

#include <cmath>
#include <string>

#include <torch/torch.h>

#include "rcm/train/pair_source.h"
#include "rcm/util/check.h"

namespace rcm {

struct SyntheticPairOptions {
  // Image size (both images).
  int height = 96;
  int width = 128;
  // Distinct items.
  int64_t items = 4;
  // Scale change drawn log-uniformly in [1/max_scale, max_scale].
  double max_scale = 1.5;
  // Rotation in [-max_rotation, max_rotation] radians.
  double max_rotation = 0.2;
  // Shift in [-max_shift, max_shift] of the image size.
  double max_shift = 0.1;
  // Perspective terms in [-max_perspective, max_perspective] / size.
  double max_perspective = 0.1;
  // true: item i is the same pair whatever the generator (drawn from a
  // generator seeded by i), so training can overfit a few pairs; false: every
  // draw is new (from the caller's generator).
  bool fixed_items = true;
};

class SyntheticPairSource : public PairSource {
 public:
  explicit SyntheticPairSource(const SyntheticPairOptions& options = {}) : options_(options) {
    RCM_CHECK(options_.height >= 16 && options_.width >= 16 && options_.items > 0 &&
                  options_.max_scale >= 1,
              "bad synthetic pair options");
  }

  int64_t size() const override { return options_.items; }

  std::string Describe() const override {
    return "synthetic homography pairs " + std::to_string(options_.width) + "x" +
           std::to_string(options_.height) + ", " + std::to_string(options_.items) + " items";
  }

  TrainingPair Get(int64_t index, at::Generator& generator) const override {
    RCM_CHECK(index >= 0 && index < size(), "index ", index, " out of range");
    torch::NoGradGuard no_grad;
    at::Generator own = at::make_generator<at::CPUGeneratorImpl>(1000003ull * (index + 1));
    at::Generator& gen = options_.fixed_items ? own : generator;
    const int64_t h = options_.height, w = options_.width;
    const int64_t ch = 2 * h, cw = 2 * w;  // canvas, image 0 in its middle
    namespace F = torch::nn::functional;
    auto canvas = torch::zeros({1, 1, ch, cw});
    for (int64_t cell : {16, 6, 3}) {
      const auto noise = torch::rand({1, 1, ch / cell + 2, cw / cell + 2}, gen);
      canvas = canvas + F::interpolate(noise, F::InterpolateFuncOptions()
                                                  .size(std::vector<int64_t>{ch, cw})
                                                  .mode(torch::kBicubic)
                                                  .align_corners(false)) /
                            static_cast<double>(cell);
    }
    canvas = (canvas - canvas.min()) / (canvas.max() - canvas.min() + 1e-6);

    auto uniform = [&](double lo, double hi) {
      return lo + (hi - lo) * torch::rand({1}, gen).item<double>();
    };
    const double s = std::exp(uniform(-1, 1) * std::log(options_.max_scale));
    const double a = uniform(-options_.max_rotation, options_.max_rotation);
    const double tx = uniform(-options_.max_shift, options_.max_shift) * w;
    const double ty = uniform(-options_.max_shift, options_.max_shift) * h;
    const double px = uniform(-options_.max_perspective, options_.max_perspective) / w;
    const double py = uniform(-options_.max_perspective, options_.max_perspective) / h;
    const double cx = w / 2.0, cy = h / 2.0;
    // H = T(c + t) · P · R·S · T(−c), image-0 pixels → image-1 pixels.
    auto mat = [](std::initializer_list<double> v) {
      return torch::tensor(std::vector<double>(v), torch::kDouble).view({3, 3});
    };
    const auto to_origin = mat({1, 0, -cx, 0, 1, -cy, 0, 0, 1});
    const auto rs = mat({s * std::cos(a), -s * std::sin(a), 0, s * std::sin(a), s * std::cos(a),
                         0, 0, 0, 1});
    const auto persp = mat({1, 0, 0, 0, 1, 0, px, py, 1});
    const auto back = mat({1, 0, cx + tx, 0, 1, cy + ty, 0, 0, 1});
    auto H = back.matmul(persp).matmul(rs).matmul(to_origin);
    H = H / H[2][2];

    // Image 1: pixel x1 shows canvas point offset + H⁻¹ x1.
    const auto Hinv = torch::inverse(H);
    const auto ys = torch::arange(h, torch::kDouble), xs = torch::arange(w, torch::kDouble);
    const auto grid = torch::meshgrid({ys, xs}, "ij");
    const auto pts = torch::stack({grid[1].flatten(), grid[0].flatten(), torch::ones({h * w},
                                   torch::kDouble)}, 0);  // [3, HW]
    const auto p0 = Hinv.matmul(pts);
    const auto x0 = p0[0] / p0[2] + w / 2.0, y0 = p0[1] / p0[2] + h / 2.0;  // canvas pixels
    const auto u = (x0 + 0.5) / cw * 2 - 1, v = (y0 + 0.5) / ch * 2 - 1;
    const auto g = torch::stack({u, v}, 1).view({1, h, w, 2}).to(torch::kFloat);
    const auto image1 = F::grid_sample(canvas, g,
                                       F::GridSampleFuncOptions()
                                           .mode(torch::kBilinear)
                                           .padding_mode(torch::kZeros)
                                           .align_corners(false));
    using torch::indexing::Slice;
    TrainingPair p;
    p.image0 = canvas.index({0, Slice(), Slice(h / 2, h / 2 + h), Slice(w / 2, w / 2 + w)})
                   .contiguous();
    p.image1 = image1[0].contiguous();
    p.geometry = PairGeometry::FromHomography(H, {h, w}, {h, w});
    p.name = "synthetic_" + std::to_string(index);
    return p;
  }

 private:
  SyntheticPairOptions options_;
};

}  // namespace rcm
