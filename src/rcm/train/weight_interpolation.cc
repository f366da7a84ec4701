#include "rcm/train/weight_interpolation.h"

#include <cmath>
#include <map>

#include "rcm/util/check.h"

namespace rcm {
namespace {

// Parameters and buffers by their state-dict names.
std::map<std::string, torch::Tensor> NamedTensors(const torch::nn::Module& m) {
  std::map<std::string, torch::Tensor> out;
  for (const auto& p : m.named_parameters(/*recurse=*/true)) out[p.key()] = p.value();
  for (const auto& b : m.named_buffers(/*recurse=*/true)) out[b.key()] = b.value();
  return out;
}

}  // namespace

WeightInterpolationResult InterpolateWeights(torch::nn::Module& tuned,
                                             const torch::nn::Module& base, double alpha,
                                             const std::string& base_name) {
  RCM_CHECK(std::isfinite(alpha) && alpha >= 0.0 && alpha <= 1.0,
            "interpolation alpha must be in [0, 1], got ", alpha);
  auto to = NamedTensors(tuned);
  const auto from = NamedTensors(base);
  // Check everything first, so that a mismatch leaves `tuned` as it was.
  for (const auto& [name, t] : to) {
    const auto it = from.find(name);
    RCM_CHECK(it != from.end(), base_name, " has no tensor '", name,
              "' (a model of another variant or configuration?)");
    RCM_CHECK(it->second.sizes() == t.sizes(), "tensor '", name, "' has shape ",
              it->second.sizes(), " in ", base_name, " but ", t.sizes(),
              " in the model interpolated");  // IntArrayRef prints as [a, b]
    RCM_CHECK(it->second.is_floating_point() == t.is_floating_point(), "tensor '", name,
              "' is floating-point in only one of the two models");
  }
  for (const auto& [name, t] : from) {
    RCM_CHECK(to.count(name), base_name, " has tensor '", name,
              "' that the model interpolated lacks (another variant or configuration?)");
  }
  WeightInterpolationResult result;
  torch::NoGradGuard no_grad;
  for (auto& [name, t] : to) {
    if (!t.is_floating_point()) {
      ++result.copied;
      continue;
    }
    const torch::Tensor b = from.at(name).to(t.device(), t.scalar_type());
    t.mul_(alpha).add_(b, 1.0 - alpha);
    ++result.interpolated;
  }
  return result;
}

}  // namespace rcm
