#include "rcm/train/weight_interpolation.h"

#include <cmath>
#include <map>

#include "rcm/io/safetensors.h"
#include "rcm/util/check.h"

namespace rcm {

WeightInterpolationResult InterpolateWeights(torch::nn::Module& tuned,
                                             const torch::nn::Module& base, double alpha,
                                             const std::string& base_name) {
  RCM_CHECK(std::isfinite(alpha) && alpha >= 0.0 && alpha <= 1.0,
            "interpolation alpha must be in [0, 1], got ", alpha);
  // The base's tensors, moved onto the line towards tuned's where the two
  // agree; LoadStateDict then checks every name, shape and type (naming the
  // first mismatch and base_name) and copies nothing unless all match.
  std::map<std::string, torch::Tensor> mixed = StateDict(base);
  const std::map<std::string, torch::Tensor> current = StateDict(tuned);
  WeightInterpolationResult result;
  torch::NoGradGuard no_grad;
  for (auto& [name, b] : mixed) {
    const auto it = current.find(name);
    if (it == current.end() || it->second.sizes() != b.sizes() ||
        it->second.is_floating_point() != b.is_floating_point()) {
      continue;  // left for LoadStateDict to refuse
    }
    const torch::Tensor& t = it->second;
    if (t.is_floating_point()) {
      b = t.mul(alpha).add(b.to(t.options()), 1.0 - alpha);
      ++result.interpolated;
    } else {
      b = t;
      ++result.copied;
    }
  }
  LoadStateDict(tuned, mixed, base_name);
  return result;
}

}  // namespace rcm
