#include "rcm/train/weight_interpolation.h"

#include <gtest/gtest.h>

#include "rcm/model/rcm_model.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

std::map<std::string, torch::Tensor> Copy(const torch::nn::Module& m) {
  std::map<std::string, torch::Tensor> out;
  for (const auto& p : m.named_parameters()) out[p.key()] = p.value().detach().clone();
  for (const auto& b : m.named_buffers()) out[b.key()] = b.value().detach().clone();
  return out;
}

TEST(WeightInterpolation, EveryFloatingTensorIsOnTheLineBetweenTheTwoModels) {
  RcmModel base{ModelConfig(Variant::kRcm)};
  RcmModel tuned{ModelConfig(Variant::kRcm)};  // another random draw
  {
    torch::NoGradGuard no_grad;  // buffers too: running statistics differ as well
    for (auto& b : tuned->buffers())
      if (b.is_floating_point()) b.add_(0.5);
    for (auto& b : tuned->buffers())
      if (!b.is_floating_point()) b.fill_(7);
  }
  const auto a = Copy(*base), t = Copy(*tuned);
  const auto result = InterpolateWeights(*tuned, *base, 0.25);
  EXPECT_GT(result.interpolated, 200);
  EXPECT_GT(result.copied, 0);  // BatchNorm's num_batches_tracked
  const auto mixed = Copy(*tuned);
  ASSERT_EQ(mixed.size(), a.size());
  int differing = 0;
  for (const auto& [name, m] : mixed) {
    if (!m.is_floating_point()) {
      EXPECT_TRUE(torch::equal(m, t.at(name))) << name;  // tuned's kept
      continue;
    }
    const auto expected = 0.75 * a.at(name) + 0.25 * t.at(name);
    EXPECT_TRUE(torch::allclose(m, expected, 1e-6, 1e-6)) << name;
    differing += !torch::equal(a.at(name), t.at(name));
  }
  EXPECT_GT(differing, 100);  // the test compares two different models
}

TEST(WeightInterpolation, AlphaZeroGivesTheBaseAndOneLeavesTheTunedModel) {
  RcmModel base{ModelConfig(Variant::kRcm)};
  RcmModel tuned{ModelConfig(Variant::kRcm)};
  const auto t = Copy(*tuned);
  InterpolateWeights(*tuned, *base, 1.0);
  for (const auto& [name, m] : Copy(*tuned)) EXPECT_TRUE(torch::equal(m, t.at(name))) << name;
  InterpolateWeights(*tuned, *base, 0.0);
  const auto a = Copy(*base);
  for (const auto& [name, m] : Copy(*tuned)) {
    if (m.is_floating_point()) {
      EXPECT_TRUE(torch::equal(m, a.at(name))) << name;
    }
  }
}

TEST(WeightInterpolation, RefusesAnotherVariantOrABadAlphaAndChangesNothing) {
  RcmModel rcm{ModelConfig(Variant::kRcm)};
  RcmModel lite{ModelConfig(Variant::kRcmLite)};
  const auto before = Copy(*rcm);
  testing::ExpectError([&] { InterpolateWeights(*rcm, *lite, 0.5, "lite.safetensors"); },
                   "lite.safetensors");
  for (double alpha : {-0.1, 1.5, std::nan("")}) {
    testing::ExpectError([&] { InterpolateWeights(*rcm, *rcm, alpha); }, "alpha must be in [0, 1]");
  }
  for (const auto& [name, m] : Copy(*rcm)) EXPECT_TRUE(torch::equal(m, before.at(name))) << name;
}

TEST(WeightInterpolation, RefusesATensorOfAnotherShapeNamingBothShapes) {
  torch::nn::Linear narrow(2, 3), wide(2, 4);
  testing::ExpectError([&] { InterpolateWeights(*narrow, *wide, 0.5, "wide.safetensors"); },
                       "weights 'wide.safetensors': tensor 'weight' has shape [4, 2] but the model expects [3, 2]");
}

}  // namespace
}  // namespace rcm
