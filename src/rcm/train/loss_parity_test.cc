// Parity of the supervision and losses with the authors' code, on their loss
// fixtures (../shared/parity/loss_*.safetensors): a textured plane rendered
// from two cameras, run through their model in validation mode and then
// through their supervision and loss code.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>

#include "rcm/io/safetensors.h"
#include "rcm/model/rcm_model.h"
#include "rcm/train/forward.h"
#include "rcm/train/losses.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

struct LossCase {
  const char* name;
  const char* weights;
  Variant variant;
};

const LossCase kLossCases[] = {
    {"loss_rcm_plane_zoom1.6", "rcm_random_weights", Variant::kRcm},
    {"loss_rcm_lite_plane_zoom0.6", "rcm_lite_random_weights", Variant::kRcmLite},
};

std::string ParityPath(const std::string& name) {
  return (testing::SharedDir() / "parity" / (name + ".safetensors")).string();
}

double RelDiff(double a, double b) { return std::abs(a - b) / std::max(std::abs(b), 1e-12); }

std::set<int64_t> AsSet(const torch::Tensor& t) {
  const auto c = t.to(torch::kCPU).contiguous();
  return std::set<int64_t>(c.data_ptr<int64_t>(), c.data_ptr<int64_t>() + c.numel());
}

// Loads a case: its fixture and its model, in eval mode (the fixtures come
// from the authors' validation path).
class LossFixture {
 protected:
  void Load(const LossCase& c) {
    case_ = c;
    torch::manual_seed(0);
    fixture_ = ReadSafetensors(ParityPath(c.name)).tensors;
    model_ = BuildRcmModel(ReadSafetensors(ParityPath(c.weights)).tensors, c.weights);
    model_->eval();
  }
  const torch::Tensor& Ref(const std::string& key) {
    auto it = fixture_.find(key);
    EXPECT_NE(it, fixture_.end()) << key;
    return it->second;
  }
  float RefScalar(const std::string& key) { return Ref(key).reshape({-1})[0].item<float>(); }
  ImageSize Size() { return {Ref("in.image0").size(2), Ref("in.image0").size(3)}; }
  PairGeometry DepthGeometry() {
    return PairGeometry::FromDepth(Ref("in.depth0")[0], Ref("in.depth1")[0], Ref("in.K0")[0],
                                   Ref("in.K1")[0], Ref("in.T_0to1")[0], Ref("in.T_1to0")[0]);
  }
  PairGeometry HomographyGeometry() {
    return PairGeometry::FromHomography(Ref("in.H_0to1"), Size(), Size());
  }
  BatchLossOptions ReferenceOptions() {
    BatchLossOptions o;
    o.supervision = SupervisionOptions::For(model_->config);
    o.supervision.reference_square_bounds = true;
    return o;
  }
  LossCase case_{};
  std::map<std::string, torch::Tensor> fixture_;
  RcmModel model_{nullptr};
};

class LossParityTest : public LossFixture, public ::testing::TestWithParam<LossCase> {
 protected:
  void SetUp() override {
    RCM_REQUIRE_SHARED_DIR();
    Load(GetParam());
  }
};

class LossBackpropTest : public LossFixture, public ::testing::Test {
 protected:
  void SetUp() override {
    RCM_REQUIRE_SHARED_DIR();
    Load(kLossCases[1]);  // RCM-Lite: the faster one
  }
};

TEST_P(LossParityTest, ModelOutputsMatchFixture) {
  torch::NoGradGuard no_grad;
  auto gen = at::make_generator<at::CPUGeneratorImpl>(0);
  const auto passes =
      ForwardCoarse(*model_, Ref("in.image0"), Ref("in.image1"), TrainingForwardOptions(), gen);
  ASSERT_EQ(passes.size(), 1u);
  const CoarsePass& p = passes[0];
  EXPECT_EQ(p.switched, Ref("out.switch")[0].item<bool>());
  EXPECT_LT((p.switch_probs - Ref("out.est_scale")[0]).abs().max().item<float>(), 1e-4);
  ASSERT_TRUE(torch::equal(p.keypoints0, Ref("out.keypoints0")[0]));
  ASSERT_EQ(p.assignments.size(), 5u);
  EXPECT_EQ(AsSet(p.i_ids), AsSet(Ref("out.i_ids")));
  ASSERT_TRUE(torch::equal(p.i_ids, Ref("out.i_ids")));
  EXPECT_TRUE(torch::equal(p.j_ids, Ref("out.j_ids")));
  EXPECT_LT((p.mconf - Ref("out.mconf")).abs().max().item<float>(), 1e-3);
  const auto expec = ForwardFine(*model_, p, p.i_ids, p.j_ids);
  EXPECT_LT((expec - Ref("out.expec_f")).abs().max().item<float>(), 1e-4);
}

TEST_P(LossParityTest, DepthSupervisionAndLosses) {
  torch::NoGradGuard no_grad;
  auto gen = at::make_generator<at::CPUGeneratorImpl>(0);
  const auto passes =
      ForwardCoarse(*model_, Ref("in.image0"), Ref("in.image1"), TrainingForwardOptions(), gen);
  const auto result = ComputeBatchLosses(*model_, passes, {DepthGeometry()}, ReferenceOptions(), gen);
  const PairSupervision& s = result.pairs[0];
  // Coarse GT: the same index sets, in the same order.
  EXPECT_TRUE(torch::equal(s.targets.coarse.i_ids, Ref("out.spv_i_ids")));
  EXPECT_TRUE(torch::equal(s.targets.coarse.j_ids, Ref("out.spv_j_ids")));
  EXPECT_TRUE(torch::equal(s.targets.switch_.spv_scale, Ref("out.spv_scale")[0]));
  EXPECT_TRUE(s.targets.switch_.valid);
  ASSERT_EQ(s.expec_f_gt.sizes(), Ref("out.expec_f_gt").sizes());
  EXPECT_LT((s.expec_f_gt - Ref("out.expec_f_gt")).abs().max().item<float>(), 1e-4);

  const LossTerms& l = result.losses;
  const std::map<std::string, torch::Tensor> ours = {
      {"loss_c", l.loss_c}, {"loss_c_pos", l.loss_c_pos}, {"loss_c_neg", l.loss_c_neg},
      {"loss_f", l.loss_f}, {"loss_s", l.loss_s},         {"loss", l.loss}};
  for (const auto& kv : ours) {
    const double ref = RefScalar("loss." + kv.first), value = kv.second.item<double>();
    std::printf("%-10s ours %.7f reference %.7f\n", kv.first.c_str(), value, ref);
    // (loss_f is exactly 0 in the RCM case: no predicted match inside its window.)
    EXPECT_NEAR(value, ref, 1e-4 * std::max(std::abs(ref), 1e-3)) << kv.first;
  }

  // The coarse loss needs all 5 layers: the last layer alone is off.
  const auto last_only = ComputeCoarseLoss({{passes[0].assignments.back()}},
                                           {s.targets.coarse.labels}, LossOptions());
  EXPECT_GT(RelDiff(last_only.pos.item<double>(), RefScalar("loss.loss_c_pos")), 1e-3);
}

// Homography supervision from in.H_0to1 (the plane's): on this plane it gives
// the same coarse GT as the depth (up to rounding at cell borders) and the
// same switch label.
TEST_P(LossParityTest, HomographySupervisionAgreesWithDepth) {
  torch::NoGradGuard no_grad;
  auto gen = at::make_generator<at::CPUGeneratorImpl>(0);
  const bool switched = Ref("out.switch")[0].item<bool>();
  const auto kp = Ref("out.keypoints0")[0];
  auto options = ReferenceOptions().supervision;
  const auto depth = SupervisePair(DepthGeometry(), switched, kp, Size(), options, gen);
  const auto homog = SupervisePair(HomographyGeometry(), switched, kp, Size(), options, gen);
  const int64_t n_ref = Ref("out.spv_i_ids").size(0);
  // Agreement of the labels (GT cell or dustbin) over all source points.
  const double agree =
      (depth.coarse.labels == homog.coarse.labels).to(torch::kDouble).mean().item<double>();
  EXPECT_GE(agree, 0.99);
  const auto both = (homog.coarse.labels == depth.coarse.labels) & (depth.coarse.labels >= 0);
  EXPECT_GE(both.sum().item<int64_t>(), static_cast<int64_t>(0.98 * n_ref));
  EXPECT_EQ(homog.switch_.switch_, depth.switch_.switch_);
  EXPECT_TRUE(torch::equal(homog.switch_.spv_scale, Ref("out.spv_scale")[0]));
  // The fine targets of the predicted matches agree to a small fraction of a
  // window wherever the depth is valid.
  const auto i_ids = Ref("out.i_ids"), j_ids = Ref("out.j_ids");
  const auto fd = ComputeFineTargets(depth.coarse.warped, i_ids, j_ids, depth.grid, options);
  const auto fh = ComputeFineTargets(homog.coarse.warped, i_ids, j_ids, homog.grid, options);
  const auto valid = WarpPoints(DepthGeometry(), kp, switched ? 1 : 0).valid.index({i_ids});
  EXPECT_LT((fd - fh).index({valid}).abs().max().item<float>(), 1e-2);
  std::printf("homography vs depth: %lld / %lld GT matches agree, label agreement %.4f; "
              "switch pairs %lld / %lld, scale %.4f / %.4f\n",
              static_cast<long long>(both.sum().item<int64_t>()),
              static_cast<long long>(n_ref), agree,
              static_cast<long long>(homog.switch_.num_pairs),
              static_cast<long long>(depth.switch_.num_pairs), homog.switch_.scale,
              depth.switch_.scale);
}

// Without the reference's bounds quirk every reference GT match is kept
// (identically) and, on the 320-wide Lite target, more are found to the right.
TEST_P(LossParityTest, SquareBoundsQuirkOnlyRemovesMatches) {
  torch::NoGradGuard no_grad;
  auto gen = at::make_generator<at::CPUGeneratorImpl>(0);
  const bool switched = Ref("out.switch")[0].item<bool>();
  auto options = SupervisionOptions::For(model_->config);
  const auto t = SupervisePair(DepthGeometry(), switched, Ref("out.keypoints0")[0], Size(),
                               options, gen);
  const auto ref_i = Ref("out.spv_i_ids");
  EXPECT_TRUE(torch::equal(t.coarse.labels.index({ref_i}), Ref("out.spv_j_ids")));
  EXPECT_GE(t.coarse.i_ids.size(0), ref_i.size(0));
  if (case_.variant == Variant::kRcmLite) {
    EXPECT_GT(t.coarse.i_ids.size(0), ref_i.size(0));
  }
}

// The losses backpropagate (training mode, fine sampling on): finite
// gradients reach the assignment, the fine stage and the switcher.
TEST_F(LossBackpropTest, LossesBackpropagate) {
  model_->train();
  auto gen = at::make_generator<at::CPUGeneratorImpl>(7);
  TrainingForwardOptions fwd;
  fwd.inference.max_keypoints = 1024;
  fwd.pad_keypoints_to = 1024;
  const auto passes = ForwardCoarse(*model_, Ref("in.image0"), Ref("in.image1"), fwd, gen);
  EXPECT_EQ(passes[0].keypoints0.size(0), 1024);
  auto options = ReferenceOptions();
  options.fine_sampling = FineSamplingOptions();
  const auto result = ComputeBatchLosses(*model_, passes, {DepthGeometry()}, options, gen);
  EXPECT_GE(result.pairs[0].fine_i_ids.size(0), 200);
  const auto& loss = result.losses.loss;
  ASSERT_TRUE(loss.requires_grad());
  ASSERT_TRUE(std::isfinite(loss.item<double>()));
  loss.backward();
  const auto params = model_->named_parameters();
  // (The dustbin's gradient underflows to 0 with these peaked random weights:
  // its probability sits below the 1e-6 clamp. It must still be finite.)
  for (const char* key : {"assign.assign_attn.temp", "dustbin", "gnn.cross_layers.0.to_qk.weight",
                          "gnn_fine.layers_sparse.1.to_v.weight", "merge_feat.weight",
                          "extractor.scale.12.weight", "extractor.merge_c.weight"}) {
    const auto* p = params.find(key);
    ASSERT_NE(p, nullptr) << key;
    ASSERT_TRUE(p->grad().defined()) << key;
    EXPECT_TRUE(torch::isfinite(p->grad()).all().item<bool>()) << key;
    if (std::string(key) != "dustbin") {
      EXPECT_GT(p->grad().abs().max().item<double>(), 0) << key;
    }
  }
}

// Below the clamp the reference's coarse loss has no gradient; with
// coarse_log_unclamped a dustbin row at p = 1e-9 gets d loss / d score =
// −α(1 − p), and rows above the clamp are unchanged.
TEST(CoarseLossTest, UnclampedLogKeepsGradientBelowEpsilon) {
  auto scores = torch::tensor({{30.f, 0.f, 0.f, 9.3f}, {0.f, 2.f, 0.f, 1.f}}).requires_grad_(true);
  const auto labels = torch::tensor({int64_t{-1}, int64_t{1}});  // dustbin; cell 1
  LossOptions reference;
  LossOptions unclamped = reference;
  unclamped.coarse_log_unclamped = true;
  auto run = [&](const LossOptions& o) {
    if (scores.grad().defined()) scores.grad().zero_();
    const auto loss = ComputeCoarseLoss({{torch::softmax(scores, -1)}}, {labels}, o);
    loss.loss.backward();
    return std::make_pair(loss, scores.grad().clone());
  };
  const auto [ref, ref_grad] = run(reference);
  const auto [unc, unc_grad] = run(unclamped);
  EXPECT_EQ(ref_grad[0][3].item<float>(), 0.f);  // p_dustbin ≈ 1e-9 < 1e-6: clamped
  EXPECT_NEAR(unc_grad[0][3].item<float>(), -0.25, 1e-3);
  EXPECT_NEAR(unc.neg.item<double>(), 0.25 * 20.7, 0.1);  // −α log(e^-20.7)
  EXPECT_NEAR(ref.neg.item<double>(), 0.25 * -std::log(1e-6), 1e-3);
  EXPECT_NEAR(unc.pos.item<double>(), ref.pos.item<double>(), 1e-6);
  EXPECT_TRUE(torch::allclose(unc_grad[1], ref_grad[1]));
}

INSTANTIATE_TEST_SUITE_P(Fixtures, LossParityTest, ::testing::ValuesIn(kLossCases),
                         [](const ::testing::TestParamInfo<LossCase>& info) {
                           std::string n = info.param.name;
                           std::replace(n.begin(), n.end(), '.', '_');
                           return n;
                         });

}  // namespace
}  // namespace rcm
