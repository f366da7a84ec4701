#include "rcm/train/matcher_init.h"

#include <gtest/gtest.h>

#include "rcm/train/descriptor_losses.h"
#include "rcm/train/forward.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

// A random image pair the extractor finds keypoints in.
torch::Tensor Image(uint64_t seed) {
  auto g = at::detail::createCPUGenerator(seed);
  namespace F = torch::nn::functional;
  auto x = torch::rand({1, 1, 12, 16}, g);
  return F::interpolate(x, F::InterpolateFuncOptions()
                               .size(std::vector<int64_t>{96, 128})
                               .mode(torch::kBilinear)
                               .align_corners(false));
}

class MatcherInitTest : public ::testing::TestWithParam<Variant> {};

TEST_P(MatcherInitTest, TheAttentionStackIsTheIdentityAndTheAssignmentIsTheDescriptors) {
  torch::manual_seed(0);
  torch::set_num_threads(1);
  RcmModel model{ModelConfig(GetParam())};
  MatcherInitOptions init;
  init.temperature = 0.05;
  InitializeMatcherFromDescriptors(*model, init);
  model->eval();
  torch::NoGradGuard no_grad;
  InferenceOptions o;
  o.max_keypoints = 64;
  o.keypoint_threshold = 0.0f;
  const PairOutput out = model->MatchPair(Image(1), Image(2), o);
  ASSERT_GT(out.descriptors0.size(1), 0);
  // desc after 5 layers (and the position encoder) = desc before.
  EXPECT_TRUE(torch::allclose(out.desc0, out.descriptors0.unsqueeze(0), 1e-5, 1e-5));
  EXPECT_TRUE(torch::allclose(out.desc1, out.descriptors1.unsqueeze(0), 1e-5, 1e-5));
  // The assignment: a softmax over the descriptor scores at the temperature, dustbin score 0.
  auto s = DescriptorScores(out.descriptors0, out.descriptors1, 0.05);
  s = torch::cat({s, torch::zeros({s.size(0), 1})}, 1);
  const auto p = torch::softmax(s, 1);
  const auto best = p.narrow(1, 0, s.size(1) - 1).max(1);
  EXPECT_TRUE(torch::allclose(out.assignment.best_p.flatten(), std::get<0>(best), 1e-4, 1e-5));
  EXPECT_TRUE(torch::equal(out.assignment.best_j.flatten(), std::get<1>(best)));
}

TEST_P(MatcherInitTest, TheFineStageStartsNearTheWindowCentre) {
  torch::manual_seed(0);
  torch::set_num_threads(1);
  RcmModel model{ModelConfig(GetParam())};
  InitializeMatcherFromDescriptors(*model, MatcherInitOptions());
  model->eval();
  torch::NoGradGuard no_grad;
  InferenceOptions o;
  o.max_keypoints = 64;
  o.keypoint_threshold = 0.0f;
  o.match_threshold = 0.0f;
  const PairOutput out = model->MatchPair(Image(3), Image(3), o);
  ASSERT_GT(out.expec_f.size(0), 0);
  EXPECT_LT(out.expec_f.narrow(1, 0, 2).abs().max().item<float>(), 0.05f);
}

INSTANTIATE_TEST_SUITE_P(Variants, MatcherInitTest,
                         ::testing::Values(Variant::kRcm, Variant::kRcmLite));

TEST(MatcherInitOptionsTest, ProjFromAMapAndBadOptions) {
  torch::manual_seed(0);
  RcmModel model{ModelConfig(Variant::kRcm)};
  MatcherInitOptions init;
  init.proj_weight = torch::randn({128, 256, 1});
  InitializeMatcherFromDescriptors(*model, init);
  const auto w = model->assign->assign_attn->proj->weight.squeeze(2);
  EXPECT_TRUE(torch::equal(w.narrow(0, 0, 128), init.proj_weight.squeeze(2)));
  EXPECT_EQ(w.narrow(0, 128, 128).abs().sum().item<float>(), 0.0f);
  EXPECT_EQ(model->dustbin.abs().sum().item<float>(), 0.0f);
  init.proj_weight = torch::randn({128, 64});
  testing::ExpectError([&] { InitializeMatcherFromDescriptors(*model, init); }, "proj_weight");
  MatcherInitOptions bad;
  bad.temperature = 0;
  testing::ExpectError([&] { InitializeMatcherFromDescriptors(*model, bad); }, "temperature");
}

}  // namespace
}  // namespace rcm
