#include "rcm/train/descriptor_losses.h"

#include <gtest/gtest.h>

#include <cmath>

#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace F = torch::nn::functional;

TEST(DescriptorLossesTest, DualSoftmaxNllMatchesTheDefinition) {
  torch::manual_seed(0);
  const auto d0 = torch::randn({8, 5}), d1 = torch::randn({8, 7});
  const auto s = DescriptorScores(d0, d1, 0.1);
  EXPECT_TRUE(torch::allclose(s, torch::matmul(d0.t(), d1) / 1.6));
  const auto i = torch::tensor({0, 2, 4}, torch::kLong), j = torch::tensor({1, 1, 6}, torch::kLong);
  const auto nll = DualSoftmaxNll(s, i, j);
  const auto p = torch::softmax(s, 1) * torch::softmax(s, 0);
  const auto expected = -torch::log(p.index({i, j}));
  EXPECT_TRUE(torch::allclose(nll, expected, 1e-5, 1e-5)) << nll << expected;
  EXPECT_EQ(DualSoftmaxNll(s, torch::zeros({0}, torch::kLong), torch::zeros({0}, torch::kLong)).numel(), 0);
}

TEST(DescriptorLossesTest, NllFallsWhenTheTrueCellsAgree) {
  // Descriptors equal to their GT cell's score better than random ones.
  torch::manual_seed(1);
  const auto d1 = F::normalize(torch::randn({16, 10}), F::NormalizeFuncOptions().dim(0)) * 4;
  const auto j = torch::tensor({3, 7, 9}, torch::kLong), i = torch::arange(3);
  const auto aligned = d1.index_select(1, j);
  const auto random = torch::randn({16, 3}) * 4;
  const double good = DualSoftmaxNll(DescriptorScores(aligned, d1, 0.1), i, j).mean().item<double>();
  const double bad = DualSoftmaxNll(DescriptorScores(random, d1, 0.1), i, j).mean().item<double>();
  EXPECT_LT(good, bad);
}

TEST(DescriptorLossesTest, MaskedCellsAreNeverChosen) {
  const auto d0 = torch::ones({4, 1}), d1 = torch::ones({4, 3});
  const auto mask = torch::tensor({true, false, true});
  const auto s = DescriptorScores(d0, d1, 0.1, mask);
  EXPECT_LT(s[0][1].item<float>(), -1e3);
  EXPECT_FLOAT_EQ(s[0][0].item<float>(), 4.0f / 1.6f);
}

TEST(DescriptorLossesTest, TeacherDescriptorsAreWindowMeans) {
  torch::manual_seed(2);
  const auto map = torch::randn({1, 3, 12, 16});
  const auto pts = torch::tensor({{8.0f, 6.0f}, {0.0f, 0.0f}, {15.0f, 11.0f}});
  const auto t = TeacherDescriptorsAt(map, pts, 4);
  ASSERT_EQ(t.sizes(), (std::vector<int64_t>{3, 3}));
  using torch::indexing::Slice;
  auto mean = [&](int64_t y0, int64_t y1, int64_t x0, int64_t x1) {
    return F::normalize(map[0].index({Slice(), Slice(y0, y1), Slice(x0, x1)}).mean({1, 2}),
                        F::NormalizeFuncOptions().dim(0));
  };
  EXPECT_TRUE(torch::allclose(t.select(1, 0), mean(4, 8, 6, 10), 1e-5, 1e-5));
  EXPECT_TRUE(torch::allclose(t.select(1, 1), mean(0, 2, 0, 2), 1e-5, 1e-5));  // clipped
  EXPECT_TRUE(torch::allclose(t.select(1, 2), mean(9, 12, 13, 16), 1e-5, 1e-5));
  testing::ExpectError([&] { TeacherDescriptorsAt(map, pts, 3); }, "window");
  testing::ExpectError([&] { TeacherDescriptorsAt(map[0], pts, 4); }, "[1, D, H, W]");
}

TEST(DescriptorLossesTest, DistillationErrors) {
  const auto t = torch::tensor({{1.0f, 0.0f}, {0.0f, 1.0f}});  // [D=2, K=2]: columns e0, e1
  const auto m = torch::tensor({{2.0f, 0.0f}, {0.0f, -1.0f}});
  const auto l2 = DistillationErrors(m, t, DistillationLossType::kSquaredError);
  EXPECT_NEAR(l2[0].item<float>(), 1.0f, 1e-6);  // right direction, twice the length
  EXPECT_NEAR(l2[1].item<float>(), 4.0f, 1e-6);
  const auto cos = DistillationErrors(m, t, DistillationLossType::kCosine);
  EXPECT_NEAR(cos[0].item<float>(), 0.0f, 1e-6);
  EXPECT_NEAR(cos[1].item<float>(), 2.0f, 1e-6);
  EXPECT_EQ(ParseDistillationLossType("cosine"), DistillationLossType::kCosine);
  testing::ExpectError([] { ParseDistillationLossType("kl"); }, "kl");
}

TEST(DescriptorLossesTest, MatchStatsCountCorrectAndNearCells) {
  // A 2×3 grid; source point k equals cell 2k. Point 0's GT is its cell,
  // point 1's a neighbour of its cell, point 2 has none.
  const auto d1 = torch::eye(6) * 8;
  const auto d0 = d1.index_select(1, torch::tensor({0, 2, 4}, torch::kLong));
  DescriptorCells gt;
  gt.cells = torch::arange(6);
  gt.labels = torch::tensor({0, 5, -1}, torch::kLong);
  gt.cols = 3;
  const auto mnn = MutualNearestStats(d0, d1, gt);
  EXPECT_EQ(mnn.matches, 3);
  EXPECT_EQ(mnn.correct, 1);
  EXPECT_EQ(mnn.near, 2);  // cell 2 = (2, 0) and GT 5 = (2, 1) are neighbours
  // Scores 8·8/16/T: at T = 0.1 a clear winner (p ≈ 1); at T = 100 every cell
  // and the dustbin are about equal, so nothing passes 0.2.
  const auto sharp = AssignmentStats(d0, d1, gt, 0.1, 0.2);
  EXPECT_EQ(sharp.matches, 3);
  EXPECT_EQ(sharp.correct, 1);
  EXPECT_EQ(AssignmentStats(d0, d1, gt, 100.0, 0.2).matches, 0);
  DescriptorCells none = gt;
  none.labels = torch::zeros({0}, torch::kLong);
  EXPECT_EQ(MutualNearestStats(torch::zeros({6, 0}), d1, none).matches, 0);
}

}  // namespace
}  // namespace rcm
