// Supervision and losses on hand-made cases with known answers.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "rcm/train/losses.h"
#include "rcm/train/supervision.h"
#include "rcm/util/check.h"

namespace rcm {
namespace {

torch::Tensor Points(const std::vector<std::pair<float, float>>& xy) {
  auto t = torch::empty({static_cast<int64_t>(xy.size()), 2});
  for (size_t i = 0; i < xy.size(); ++i) {
    t[i][0] = xy[i].first;
    t[i][1] = xy[i].second;
  }
  return t;
}

torch::Tensor Homography(std::vector<float> v) {
  return torch::tensor(v, torch::kFloat).view({3, 3});
}

torch::Tensor Longs(const std::vector<int64_t>& v) { return torch::tensor(v, torch::kLong); }

class SupervisionTest : public ::testing::Test {
 protected:
  void SetUp() override { torch::manual_seed(0); }
  // 64×96 images, stride 8: a 8×12 grid.
  const ImageSize size_{64, 96};
  SupervisionOptions options_;  // RCM: stride 8, window 5
  at::Generator gen_ = at::make_generator<at::CPUGeneratorImpl>(42);
};

TEST_F(SupervisionTest, KnownHomographyGivesKnownMatches) {
  const auto geometry = PairGeometry::FromHomography(Homography({1, 0, 16, 0, 1, 8, 0, 0, 1}),
                                                     size_, size_);
  // (10, 10) → (26, 18): cell (3, 2), j = 27; (30, 21) → (46, 29): (6, 4), j = 54.
  const auto kp = Points({{10, 10}, {30, 21}});
  const auto t = SupervisePair(geometry, false, kp, size_, options_, gen_);
  EXPECT_EQ(t.grid.rows, 8);
  EXPECT_EQ(t.grid.cols, 12);
  EXPECT_TRUE(torch::equal(t.coarse.labels, Longs({27, 54})));
  EXPECT_TRUE(torch::equal(t.coarse.i_ids, Longs({0, 1})));
  EXPECT_TRUE(torch::equal(t.coarse.j_ids, Longs({27, 54})));
  EXPECT_TRUE(torch::allclose(t.coarse.warped, Points({{26, 18}, {46, 29}})));
  // Fine targets: (warped − grid point) / 2 / (5/2) = offset / 4.
  const auto f = ComputeFineTargets(t.coarse.warped, t.coarse.i_ids, t.coarse.j_ids, t.grid,
                                    options_);
  EXPECT_TRUE(torch::allclose(f, Points({{0.5f, 0.5f}, {-0.5f, -0.75f}})));

  // A scaling: (5, 5) → (10, 10): cell (1, 1), j = 13.
  const auto scale = PairGeometry::FromHomography(Homography({2, 0, 0, 0, 2, 0, 0, 0, 1}),
                                                  size_, size_);
  const auto s = SupervisePair(scale, false, Points({{5, 5}}), size_, options_, gen_);
  EXPECT_TRUE(torch::equal(s.coarse.labels, Longs({13})));
}

TEST_F(SupervisionTest, SwitchedPairsWarpFromImageOne) {
  // Switched: the keypoints are in image 1 and go back through H⁻¹.
  const auto geometry = PairGeometry::FromHomography(Homography({1, 0, 16, 0, 1, 8, 0, 0, 1}),
                                                     size_, size_);
  const auto t = SupervisePair(geometry, true, Points({{42, 26}}), size_, options_, gen_);
  EXPECT_TRUE(torch::allclose(t.coarse.warped, Points({{26, 18}})));
  EXPECT_TRUE(torch::equal(t.coarse.labels, Longs({27})));
}

TEST_F(SupervisionTest, KeypointWarpedOutsideIsDustbin) {
  const auto right = PairGeometry::FromHomography(Homography({1, 0, 16, 0, 1, 8, 0, 0, 1}),
                                                  size_, size_);
  // (90, 10) → (106, 18): beyond W − 1; (10, 60) → (26, 68): below; (10, 10) inside.
  const auto t = SupervisePair(right, false, Points({{90, 10}, {10, 60}, {10, 10}}), size_,
                               options_, gen_);
  EXPECT_TRUE(torch::equal(t.coarse.labels, Longs({-1, -1, 27})));
  EXPECT_TRUE(torch::equal(t.coarse.i_ids, Longs({2})));
  // (16, 30) → (0, 30): x = 0 is not inside (0 < x is strict).
  const auto left = PairGeometry::FromHomography(Homography({1, 0, -16, 0, 1, 0, 0, 0, 1}),
                                                 size_, size_);
  const auto u = SupervisePair(left, false, Points({{16, 30}, {2, 30}, {17, 30}}), size_,
                               options_, gen_);
  EXPECT_TRUE(torch::equal(u.coarse.labels, Longs({-1, -1, 48})));
  // Behind the horizon (w ≤ 0) is invalid too.
  const auto w = WarpByHomography(Points({{10, 10}}), Homography({1, 0, 0, 0, 1, 0, 0, 0, -1}),
                                  size_);
  EXPECT_FALSE(w.valid[0].item<bool>());
}

TEST_F(SupervisionTest, TwoKeypointsInOneCellBothKeepTheirMatch) {
  const auto geometry = PairGeometry::FromHomography(Homography({1, 0, 16, 0, 1, 8, 0, 0, 1}),
                                                     size_, size_);
  // (10, 10) → (26, 18) and (11, 9) → (27, 17): both nearest to grid point (24, 16).
  const auto t = SupervisePair(geometry, false, Points({{10, 10}, {11, 9}}), size_, options_,
                               gen_);
  EXPECT_TRUE(torch::equal(t.coarse.labels, Longs({27, 27})));
  EXPECT_TRUE(torch::equal(t.coarse.i_ids, Longs({0, 1})));
}

// A fronto-parallel plane at depth 2, camera moved 0.16 m to the left: a
// shift of f·t/z = 8 px to the right.
struct PlaneScene {
  torch::Tensor K = torch::tensor({100.f, 0.f, 48.f, 0.f, 100.f, 32.f, 0.f, 0.f, 1.f}).view({3, 3});
  torch::Tensor depth0 = torch::full({64, 96}, 2.0f);
  torch::Tensor depth1 = torch::full({64, 96}, 2.0f);
  torch::Tensor T = torch::eye(4);
  PlaneScene() { T[0][3] = 0.16f; }
  PairGeometry Geometry() const { return PairGeometry::FromDepth(depth0, depth1, K, K, T); }
};

TEST_F(SupervisionTest, DepthWarpMatchesThePlaneHomography) {
  PlaneScene scene;
  const auto kp = Points({{21, 18}, {41, 18}, {61, 40}});
  const auto d = WarpPoints(scene.Geometry(), kp, 0);
  const auto h = WarpByHomography(kp, Homography({1, 0, 8, 0, 1, 0, 0, 0, 1}), size_);
  EXPECT_TRUE(d.valid.all().item<bool>());
  // (The reference's z + 1e-4 divisor moves points by ~5e-5 of their distance to 0.)
  EXPECT_LT((d.points - h.points).abs().max().item<float>(), 5e-3);
  // Back from image 1 with the inverse pose (T_1to0 derived when not given).
  const auto back = WarpPoints(scene.Geometry(), d.points, 1);
  EXPECT_LT((back.points - kp).abs().max().item<float>(), 1e-2);
}

TEST_F(SupervisionTest, InvalidOrInconsistentDepthIsDustbin) {
  PlaneScene scene;
  const auto kp = Points({{21, 18}, {41, 18}, {61, 40}});
  scene.depth0[18][21] = 0;  // no depth at the first keypoint
  // The third lands at (69, 40): the target sees something 40 % nearer there.
  scene.depth1.index_put_({torch::indexing::Slice(38, 43), torch::indexing::Slice(66, 72)}, 1.2f);
  const auto t = SupervisePair(scene.Geometry(), false, kp, size_, options_, gen_);
  // The second: (49, 18) → cell (6, 2), j = 30.
  EXPECT_TRUE(torch::equal(t.coarse.labels, Longs({-1, 30, -1})));
  // 15 % off is still consistent (threshold 20 %).
  scene.depth1.index_put_({torch::indexing::Slice(38, 43), torch::indexing::Slice(66, 72)}, 1.7f);
  const auto u = SupervisePair(scene.Geometry(), false, kp, size_, options_, gen_);
  EXPECT_EQ(u.coarse.labels[2].item<int64_t>(), 5 * 12 + 9);
}

TEST_F(SupervisionTest, SquareBoundsQuirk) {
  // Target 64×96: with the quirk only x < 63 yields coarse GT.
  const auto geometry = PairGeometry::FromHomography(Homography({1, 0, 0, 0, 1, 0, 0, 0, 1}),
                                                     size_, size_);
  const auto kp = Points({{40, 20}, {70, 20}});
  auto options = options_;
  EXPECT_TRUE(torch::equal(SupervisePair(geometry, false, kp, size_, options, gen_).coarse.labels,
                           Longs({29, 33})));
  options.reference_square_bounds = true;
  EXPECT_TRUE(torch::equal(SupervisePair(geometry, false, kp, size_, options, gen_).coarse.labels,
                           Longs({29, -1})));
}

// Zoom by `z` about the centre of a size×size image: image-0 → image-1 pixels.
torch::Tensor Zoom(float z, float size) {
  const float c = size / 2;
  return Homography({z, 0, c - z * c, 0, z, c - z * c, 0, 0, 1});
}

// Keypoints on a regular lattice with `step` spacing inside [lo, hi].
torch::Tensor Lattice(float lo, float hi, float step) {
  std::vector<std::pair<float, float>> p;
  for (float y = lo; y <= hi; y += step) {
    for (float x = lo; x <= hi; x += step) p.emplace_back(x, y);
  }
  return Points(p);
}

TEST_F(SupervisionTest, SwitchLabelForTwoTimesZoomInEitherDirection) {
  const ImageSize s{128, 128};
  // Image 1 shows the centre of image 0 magnified 2×: image 1 has the larger
  // scale, so the pair should be switched (s = d_A / d_B = 0.5).
  const auto zoom_in = PairGeometry::FromHomography(Zoom(2, 128), s, s);
  const auto a = SupervisePair(zoom_in, false, Lattice(36, 92, 4), s, options_, gen_);
  ASSERT_TRUE(a.switch_.valid);
  EXPECT_GT(a.switch_.num_pairs, 100);
  EXPECT_NEAR(a.switch_.scale, 0.5, 1e-3);
  EXPECT_TRUE(a.switch_.switch_);
  EXPECT_TRUE(torch::equal(a.switch_.spv_scale, torch::tensor({1.0f, 0.0f})));
  // The same pair seen from image 1 as the source (already switched): the
  // ratio is still in the caller's order.
  const auto b = SupervisePair(zoom_in, true, Lattice(8, 120, 8), s, options_, gen_);
  ASSERT_TRUE(b.switch_.valid);
  EXPECT_NEAR(b.switch_.scale, 0.5, 1e-3);
  EXPECT_TRUE(b.switch_.switch_);

  // Zoom out: image 0 has the larger scale, no switch (s = 2).
  const auto zoom_out = PairGeometry::FromHomography(Zoom(0.5f, 128), s, s);
  const auto c = SupervisePair(zoom_out, false, Lattice(8, 120, 8), s, options_, gen_);
  ASSERT_TRUE(c.switch_.valid);
  EXPECT_NEAR(c.switch_.scale, 2.0, 1e-3);
  EXPECT_FALSE(c.switch_.switch_);
  EXPECT_TRUE(torch::equal(c.switch_.spv_scale, torch::tensor({0.0f, 1.0f})));
  const auto d = SupervisePair(zoom_out, true, Lattice(36, 92, 4), s, options_, gen_);
  ASSERT_TRUE(d.switch_.valid);
  EXPECT_NEAR(d.switch_.scale, 2.0, 1e-3);
  EXPECT_FALSE(d.switch_.switch_);

  // A 4× zoom is clamped to 1/3.
  const auto far = PairGeometry::FromHomography(Zoom(4, 128), s, s);
  const auto e = SupervisePair(far, false, Lattice(50, 78, 2), s, options_, gen_);
  ASSERT_TRUE(e.switch_.valid);
  EXPECT_NEAR(e.switch_.scale, 1.0 / 3, 1e-9);
}

TEST_F(SupervisionTest, SwitchPairsAreSampledDeterministically) {
  const ImageSize s{256, 256};
  const auto zoom_in = PairGeometry::FromHomography(Zoom(2, 256), s, s);
  const auto kp = Lattice(68, 188, 4);  // 31 × 31 points, each a pair
  auto g1 = at::make_generator<at::CPUGeneratorImpl>(5);
  auto g2 = at::make_generator<at::CPUGeneratorImpl>(5);
  const auto a = SupervisePair(zoom_in, false, kp, s, options_, g1);
  const auto b = SupervisePair(zoom_in, false, kp, s, options_, g2);
  EXPECT_GT(a.switch_.num_pairs, options_.switch_max_pairs);
  EXPECT_EQ(a.switch_.scale, b.switch_.scale);
  EXPECT_NEAR(a.switch_.scale, 0.5, 1e-3);
  EXPECT_TRUE(a.switch_.switch_);
}

TEST_F(SupervisionTest, NoPairsMeansNoSwitchLabel) {
  const auto geometry = PairGeometry::FromHomography(Homography({1, 0, 500, 0, 1, 0, 0, 0, 1}),
                                                     size_, size_);
  const auto t = SupervisePair(geometry, false, Points({{10, 10}, {20, 20}}), size_, options_, gen_);
  EXPECT_EQ(t.coarse.i_ids.size(0), 0);
  EXPECT_FALSE(t.switch_.valid);
  EXPECT_TRUE(torch::equal(t.switch_.spv_scale, torch::tensor({0.0f, 1.0f})));
}

TEST_F(SupervisionTest, FineSamplingCounts) {
  auto range = [](int64_t n) { return torch::arange(n, torch::kLong); };
  FineSamplingOptions o;  // 20 %, at least 200
  // 2000 GT, 100 predictions: budget 400 = the 100 predictions + 300 GT.
  auto a = SampleFineMatches(range(100), range(100), range(2000), range(2000) + 5, o, gen_);
  EXPECT_EQ(a.num_predicted, 100);
  EXPECT_EQ(a.num_padded, 300);
  EXPECT_EQ(a.i_ids.size(0), 400);
  EXPECT_TRUE(torch::equal(a.i_ids.narrow(0, 0, 100), range(100)));
  // The pads are GT matches (i, j) pairs.
  EXPECT_TRUE(torch::equal(a.j_ids.narrow(0, 100, 300), a.i_ids.narrow(0, 100, 300) + 5));
  // 1000 predictions: 200 of them (random, distinct, ascending) + 200 GT.
  auto b = SampleFineMatches(range(1000), range(1000), range(2000), range(2000), o, gen_);
  EXPECT_EQ(b.num_predicted, 200);
  EXPECT_EQ(b.num_padded, 200);
  const auto kept = b.i_ids.narrow(0, 0, 200);
  EXPECT_EQ(std::get<0>(at::_unique(kept)).size(0), 200);
  EXPECT_TRUE(torch::equal(kept, std::get<0>(kept.sort())));
  // 500 GT (budget 100 < 200): only GT matches, 200 of them.
  auto c = SampleFineMatches(range(50), range(50), range(500), range(500), o, gen_);
  EXPECT_EQ(c.num_predicted, 0);
  EXPECT_EQ(c.num_padded, 200);
  // No GT: the predictions unchanged.
  auto d = SampleFineMatches(range(30), range(30), range(0), range(0), o, gen_);
  EXPECT_EQ(d.num_padded, 0);
  EXPECT_TRUE(torch::equal(d.i_ids, range(30)));
  // Deterministic given the generator's seed.
  auto g1 = at::make_generator<at::CPUGeneratorImpl>(3);
  auto g2 = at::make_generator<at::CPUGeneratorImpl>(3);
  EXPECT_TRUE(torch::equal(SampleFineMatches(range(1000), range(1000), range(2000), range(2000), o, g1).i_ids,
                           SampleFineMatches(range(1000), range(1000), range(2000), range(2000), o, g2).i_ids));
}

TEST_F(SupervisionTest, BadInputsThrow) {
  EXPECT_THROW(WarpByHomography(torch::zeros({3, 3}), torch::eye(3), size_), Error);
  EXPECT_THROW(WarpByHomography(torch::zeros({3, 2}), torch::eye(4), size_), Error);
  EXPECT_THROW(PairGeometry::FromDepth(torch::ones({64, 96}), torch::ones({64, 96}), torch::eye(3),
                                       torch::eye(3), torch::eye(3)),
               Error);
  PairGeometry g = PairGeometry::FromHomography(torch::eye(3), size_, size_);
  g.size1 = {0, 0};
  EXPECT_THROW(g.Check(), Error);
  SupervisionOptions o;
  o.fine_window = 4;
  EXPECT_THROW(o.Check(), Error);
  EXPECT_THROW(TargetGrid::For({60, 96}, 8), Error);
  FineSamplingOptions f;
  f.max_ratio = 0;
  EXPECT_THROW(f.Check(), Error);
}

// ---- Losses ----

// Rows labelled kIgnoreLabel are in neither term: the loss equals that of
// the other rows alone.
TEST(LossesTest, IgnoredRowsAreLeftOutOfTheCoarseLoss) {
  const auto logits = torch::tensor({1.0f, 2.0f, 0.5f, 0.1f, 0.2f, 3.0f, 2.0f, 0.0f, 0.0f, 0.3f,
                                     0.9f, 0.1f})
                          .view({4, 3});
  const auto P = torch::softmax(logits, 1);
  const auto with_ignored =
      ComputeCoarseLoss({{P}}, {Longs({1, kIgnoreLabel, -1, kIgnoreLabel})}, LossOptions());
  const auto kept = torch::tensor({0, 2}, torch::kLong);
  const auto without =
      ComputeCoarseLoss({{P.index_select(0, kept)}}, {Longs({1, -1})}, LossOptions());
  EXPECT_NEAR(with_ignored.pos.item<double>(), without.pos.item<double>(), 1e-7);
  EXPECT_NEAR(with_ignored.neg.item<double>(), without.neg.item<double>(), 1e-7);
  EXPECT_NEAR(with_ignored.loss.item<double>(), without.loss.item<double>(), 1e-7);
}

TEST(LossesTest, CoarseFocalAndNllOnAHandMadeAssignment) {
  // 3 source points, 2 cells + dustbin; labels: cell 1, dustbin, cell 0.
  const auto logits = torch::tensor({1.0f, 2.0f, 0.5f, 0.1f, 0.2f, 3.0f, 2.0f, 0.0f, 0.0f})
                          .view({3, 3})
                          .requires_grad_();
  const auto P = torch::softmax(logits, 1);
  const auto labels = Longs({1, -1, 0});
  const auto p = P.detach();
  auto focal = [](double q) { return -0.25 * std::pow(1 - q, 2) * std::log(q); };
  const double pos = (focal(p[0][1].item<double>()) + focal(p[2][0].item<double>())) / 2;
  const double neg = focal(p[1][2].item<double>());
  // Two layers: the same matrix twice averages to itself.
  auto c = ComputeCoarseLoss({{P}, {P}}, {labels}, LossOptions());
  EXPECT_NEAR(c.pos.item<double>(), pos, 1e-6);
  EXPECT_NEAR(c.neg.item<double>(), neg, 1e-6);
  EXPECT_NEAR(c.loss.item<double>(), pos + neg, 1e-6);
  c.loss.backward();
  ASSERT_TRUE(logits.grad().defined());
  EXPECT_TRUE(torch::isfinite(logits.grad()).all().item<bool>());
  EXPECT_GT(logits.grad().abs().sum().item<double>(), 0);

  LossOptions nll;
  nll.coarse_type = CoarseLossType::kNll;
  const auto n = ComputeCoarseLoss({{p}}, {labels}, nll);
  EXPECT_NEAR(n.pos.item<double>(),
              -(std::log(p[0][1].item<double>()) + std::log(p[2][0].item<double>())) / 2, 1e-6);
  EXPECT_NEAR(n.neg.item<double>(), -std::log(p[1][2].item<double>()), 1e-6);

  // Layers average: a second, different layer.
  const auto P2 = torch::softmax(logits.detach() * 2, 1);
  const auto one = ComputeCoarseLoss({{P2}}, {labels}, LossOptions());
  const auto both = ComputeCoarseLoss({{p}, {P2}}, {labels}, LossOptions());
  EXPECT_NEAR(both.pos.item<double>(), (pos + one.pos.item<double>()) / 2, 1e-6);

  // All dustbin: pos is 0 and the loss stays finite.
  const auto d = ComputeCoarseLoss({{p}}, {Longs({-1, -1, -1})}, LossOptions());
  EXPECT_EQ(d.pos.item<double>(), 0);
  EXPECT_TRUE(std::isfinite(d.loss.item<double>()));
  EXPECT_THROW(ComputeCoarseLoss({{p}}, {Longs({2, -1, 0})}, LossOptions()), Error);
}

TEST(LossesTest, FineLossWeightsByInverseStd) {
  // Rows: inside (std 0.5), inside (std 1), outside (std 0.25).
  const auto expec = torch::tensor({0.1f, 0.2f, 0.5f, -0.3f, 0.0f, 1.0f, 0.0f, 0.0f, 0.25f})
                         .view({3, 3})
                         .requires_grad_();
  const auto gt = torch::tensor({0.0f, 0.0f, 0.5f, 0.5f, 3.0f, 0.0f}).view({3, 2});
  const double mean_inv = (2 + 1 + 4) / 3.0;  // over all matches
  const double expected = ((2 / mean_inv) * (0.01 + 0.04) + (1 / mean_inv) * (0.64 + 0.25)) / 2;
  auto l = ComputeFineLoss(expec, gt, LossOptions());
  EXPECT_NEAR(l.item<double>(), expected, 1e-6);
  l.backward();
  // No gradient through the std nor on the outside match.
  EXPECT_EQ(expec.grad().select(1, 2).abs().sum().item<double>(), 0);
  EXPECT_EQ(expec.grad()[2].abs().sum().item<double>(), 0);
  EXPECT_GT(expec.grad()[0].abs().sum().item<double>(), 0);

  // None inside (or none at all): 0, still differentiable.
  const auto none = ComputeFineLoss(expec, torch::full({3, 2}, 2.0f), LossOptions());
  EXPECT_EQ(none.item<double>(), 0);
  EXPECT_TRUE(none.requires_grad());
  const auto empty = ComputeFineLoss(torch::zeros({0, 3}), torch::zeros({0, 2}), LossOptions());
  EXPECT_EQ(empty.item<double>(), 0);
  // A non-finite target outside the window is harmless.
  const auto inf_gt = torch::tensor({0.0f, 0.0f, INFINITY, 0.0f, 0.5f, 0.5f}).view({3, 2});
  EXPECT_TRUE(std::isfinite(ComputeFineLoss(expec, inf_gt, LossOptions()).item<double>()));
}

TEST(LossesTest, SwitchFocalLoss) {
  const auto probs = torch::tensor({0.7f, 0.3f, 0.4f, 0.6f}).view({2, 2}).requires_grad_();
  const auto target = torch::tensor({1.0f, 0.0f, 1.0f, 0.0f}).view({2, 2});
  auto focal = [](double q) { return -std::pow(1 - q, 2) * std::log(q); };
  const auto l = ComputeSwitchLoss(probs, target, torch::Tensor(), LossOptions());
  EXPECT_NEAR(l.item<double>(), (focal(0.7) + focal(0.4)) / 2, 1e-6);
  const auto v = ComputeSwitchLoss(probs, target, torch::tensor({false, true}), LossOptions());
  EXPECT_NEAR(v.item<double>(), focal(0.4), 1e-6);
  const auto none = ComputeSwitchLoss(probs, target, torch::tensor({false, false}), LossOptions());
  EXPECT_EQ(none.item<double>(), 0);
  auto terms = CombineLosses({l * 0 + 1, l * 0 + 2, l * 0 + 3}, l * 0 + 4, l, LossOptions());
  EXPECT_NEAR(terms.loss.item<double>(), 1 + 4 + l.item<double>(), 1e-6);
  terms.loss.backward();
  EXPECT_GT(probs.grad().abs().sum().item<double>(), 0);
}

}  // namespace
}  // namespace rcm
