// Parity of the port with the authors' PyTorch outputs (../shared/parity),
// stage by stage (each stage fed the fixture's inputs) and end to end.
#include <gtest/gtest.h>

#include <cmath>
#include <map>

#include "rcm/io/safetensors.h"
#include "rcm/model/rcm_model.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

using Tensors = std::map<std::string, torch::Tensor>;

struct Case {
  const char* name;
  const char* weights;
  Variant variant;
  bool switched;
};

const Case kCases[] = {
    {"rcm_indoor_320x240", "rcm_random_weights", Variant::kRcm, true},
    {"rcm_outdoor_384x288", "rcm_random_weights", Variant::kRcm, true},
    {"rcm_outdoor_384x288_noswitch", "rcm_random_weights", Variant::kRcm, false},
    {"rcm_lite_outdoor_384x288", "rcm_lite_random_weights", Variant::kRcmLite, true},
};

std::string ParityPath(const std::string& name) {
  return (testing::SharedDir() / "parity" / (name + ".safetensors")).string();
}

// Max |a - b| relative to max |b|.
double RelError(const torch::Tensor& a, const torch::Tensor& b) {
  const auto ref = b.to(torch::kDouble);
  const double scale = std::max(ref.abs().max().item<double>(), 1e-12);
  return (a.to(torch::kDouble) - ref).abs().max().item<double>() / scale;
}

class ParityTest : public ::testing::TestWithParam<Case> {
 protected:
  void SetUp() override {
    RCM_REQUIRE_SHARED_DIR();
    torch::manual_seed(0);
    const Case& c = GetParam();
    fixture_ = ReadSafetensors(ParityPath(c.name)).tensors;
    auto weights = ReadSafetensors(ParityPath(c.weights)).tensors;
    for (const auto& kv : fixture_) {
      if (kv.first.rfind("override.", 0) == 0) weights[kv.first.substr(9)] = kv.second;
    }
    model_ = BuildRcmModel(weights, c.weights);
  }
  const torch::Tensor& Ref(const std::string& key) {
    auto it = fixture_.find("out." + key);
    if (it == fixture_.end()) it = fixture_.find(key);
    EXPECT_NE(it, fixture_.end()) << key;
    return it->second;
  }
  Tensors fixture_;
  RcmModel model_{nullptr};
  InferenceOptions options_;
};

TEST_P(ParityTest, VariantIsDetectedFromKeys) {
  EXPECT_EQ(model_->config.variant, GetParam().variant);
}

TEST_P(ParityTest, ExtractorSwitcherAndBranches) {
  torch::InferenceMode guard;
  const auto img0 = Ref("in.image0"), img1 = Ref("in.image1");
  const auto f = model_->extractor->Forward(torch::cat({img0, img1}), options_.nms_radius);
  const auto probs = model_->extractor->EstimateScale(f.cDa.narrow(0, 0, 1), f.cDa.narrow(0, 1, 1));
  EXPECT_LT(RelError(probs, Ref("est_scale")), 1e-4);
  const bool switched = probs[0][0].item<float>() > 0.5f;
  EXPECT_EQ(switched, GetParam().switched);
  EXPECT_EQ(switched, Ref("switch")[0].item<bool>());
  const auto fs = f.Split();
  const auto &src = fs[switched ? 1 : 0], &tgt = fs[switched ? 0 : 1];

  // Keypoints: same set and order, scores within float noise.
  const auto kp = SelectKeypoints(src.scores[0], img0.size(2), img0.size(3), options_);
  const auto ref_kp = Ref("keypoints0")[0];
  ASSERT_EQ(kp.xy.size(0), ref_kp.size(0));
  EXPECT_TRUE(torch::equal(kp.xy, ref_kp));
  EXPECT_LT(RelError(kp.scores, Ref("scores0")[0]), 1e-4);

  // Branches, fed the fixture's keypoints.
  const auto d0 = model_->extractor->SparseDescriptors(src, ref_kp);
  EXPECT_LT(RelError(d0, Ref("descriptors0")), 1e-4);
  const auto d1 = model_->extractor->DenseDescriptors(tgt);
  EXPECT_LT(RelError(d1, Ref("descriptors1").flatten(2)), 1e-4);
}

// The encoder's high-resolution blocks in row strips (the memory saver for
// large images) give the whole-image features: strips of 8 x1 rows, the
// smallest allowed, so every inner edge and halo is exercised.
TEST_P(ParityTest, ExtractorInStripsEqualsWholeImages) {
  torch::InferenceMode guard;
  const auto images = torch::cat({Ref("in.image0"), Ref("in.image1")});
  const int64_t strip = 2 * 8 * images.size(0) * 64 * images.size(3);
  const auto whole = model_->extractor->Forward(images, options_.nms_radius, 0);
  const auto strips = model_->extractor->Forward(images, options_.nms_radius, strip);
  EXPECT_LT(RelError(strips.d1, whole.d1), 1e-5);
  EXPECT_LT(RelError(strips.d2, whole.d2), 1e-5);
  EXPECT_LT(RelError(strips.cDa, whole.cDa), 1e-5);
  EXPECT_LT(RelError(strips.feat_f, whole.feat_f), 1e-5);
  EXPECT_LT(RelError(strips.scores, whole.scores), 1e-5);
  if (whole.d4.defined()) {
    EXPECT_LT(RelError(strips.d4, whole.d4), 1e-5);
  }
}

TEST_P(ParityTest, AttentionFromFixtureDescriptors) {
  torch::InferenceMode guard;
  const auto img0 = Ref("in.image0");
  const ImageSize size{img0.size(2), img0.size(3)};
  for (long block : {0L, 1L << 18}) {  // unblocked and blocked: the same numbers
    InferenceOptions options;
    options.attention_block_elements = block;
    torch::Tensor d0, d1;
    std::tie(d0, d1) = model_->Attend(Ref("descriptors0"), Ref("keypoints0")[0], Ref("scores0")[0],
                                      size, Ref("descriptors1").flatten(2), Ref("keypoints1")[0],
                                      Ref("scores1")[0], size, torch::Tensor(), options);
    EXPECT_LT(RelError(d0, Ref("desc0")), 1e-4) << "block " << block;
    EXPECT_LT(RelError(d1, Ref("desc1")), 1e-4) << "block " << block;
  }
}

TEST_P(ParityTest, AssignmentFromFixtureDescriptors) {
  torch::InferenceMode guard;
  const auto P = model_->assign(Ref("desc0"), Ref("desc1"), model_->dustbin, torch::Tensor());
  const auto s = SummarizeAssignment(P);
  const auto ref_j = Ref("assign_best_j")[0];
  // An index may differ only where two cells are tied within float noise.
  const auto differ = s.best_j[0] != ref_j;
  if (differ.any().item<bool>()) {
    const auto rows = torch::nonzero(differ).select(1, 0);
    const auto p_ours = P[0].index({rows, s.best_j[0].index({rows})});
    const auto p_ref = P[0].index({rows, ref_j.index({rows})});
    EXPECT_LT((p_ours - p_ref).abs().max().item<float>(), 1e-3);
    EXPECT_LE(rows.size(0), ref_j.size(0) / 100);
  }
  // The temperature 0.02 amplifies float noise in the logits ~60×.
  EXPECT_LT((s.best_p[0] - Ref("assign_best_p")[0]).abs().max().item<float>(), 1e-3);
  EXPECT_LT((s.dustbin_p[0] - Ref("assign_dustbin_p")[0]).abs().max().item<float>(), 1e-3);
  EXPECT_LT((s.row_sum[0] - 1).abs().max().item<float>(), 1e-5);
}

TEST_P(ParityTest, FineFromFixtureMatches) {
  torch::InferenceMode guard;
  const bool switched = GetParam().switched;
  const auto img0 = Ref("in.image0"), img1 = Ref("in.image1");
  const auto f = model_->extractor->Forward(torch::cat({img0, img1}), options_.nms_radius);
  const auto fs = f.Split();
  const auto &src = fs[switched ? 1 : 0], &tgt = fs[switched ? 0 : 1];
  const int64_t grid_w = img0.size(3) / model_->config.coarse_stride();
  const auto expec = model_->Refine(src.feat_f, tgt.feat_f, Ref("desc0"), Ref("desc1"),
                                    Ref("keypoints0")[0], Ref("i_ids"), Ref("j_ids"), grid_w);
  ASSERT_EQ(expec.sizes(), Ref("expec_f").sizes());
  EXPECT_LT((expec - Ref("expec_f")).abs().max().item<float>(), 1e-4);
}

TEST_P(ParityTest, EndToEndMatches) {
  torch::InferenceMode guard;
  const auto out = model_->MatchPair(Ref("in.image0"), Ref("in.image1"), options_);
  EXPECT_EQ(out.switched, GetParam().switched);
  const auto ref0 = Ref("mkpts0_f"), ref1 = Ref("mkpts1_f");
  const int64_t n_ref = ref0.size(0);
  ASSERT_GT(n_ref, 0);
  // The source point identifies a match (many-to-one: source points are unique).
  const auto& ref_src = out.switched ? ref1 : ref0;
  const auto& our_src = out.switched ? out.mkpts1_f : out.mkpts0_f;
  std::map<std::pair<int, int>, int64_t> ours;
  for (int64_t i = 0; i < our_src.size(0); ++i) {
    ours[{static_cast<int>(std::lround(our_src[i][0].item<float>())),
          static_cast<int>(std::lround(our_src[i][1].item<float>()))}] = i;
  }
  int64_t reproduced = 0;
  for (int64_t i = 0; i < n_ref; ++i) {
    auto it = ours.find({static_cast<int>(std::lround(ref_src[i][0].item<float>())),
                         static_cast<int>(std::lround(ref_src[i][1].item<float>()))});
    if (it == ours.end()) continue;
    const double e0 = (out.mkpts0_f[it->second] - ref0[i]).abs().max().item<double>();
    const double e1 = (out.mkpts1_f[it->second] - ref1[i]).abs().max().item<double>();
    if (e0 < 1e-3 && e1 < 1e-3) ++reproduced;
  }
  EXPECT_GE(reproduced, static_cast<int64_t>(std::ceil(0.99 * n_ref)))
      << reproduced << " of " << n_ref << " reference matches reproduced";
  EXPECT_LE(std::abs(out.mkpts0_f.size(0) - n_ref), n_ref / 100 + 1);
  if (!out.switched) {  // (the authors overwrite mkpts0_c in the switched case)
    EXPECT_LT((out.mkpts0_c - Ref("mkpts0_c")).abs().max().item<float>(), 1e-3);
    EXPECT_LT((out.mkpts1_c - Ref("mkpts1_c")).abs().max().item<float>(), 1e-3);
  }
}

// A batch of two pairs gives each pair's own result.
TEST_P(ParityTest, BatchOfPairsMatchesSinglePairs) {
  if (std::string(GetParam().name) != "rcm_indoor_320x240") GTEST_SKIP() << "one case suffices";
  torch::InferenceMode guard;
  const auto a = Ref("in.image0"), b = Ref("in.image1");
  const auto single = model_->MatchPair(a, b, options_);
  const auto flipped = model_->MatchPair(b, a, options_);
  const auto batch = model_->Match(torch::cat({a, b}), torch::cat({b, a}), options_);
  ASSERT_EQ(batch.size(), 2u);
  EXPECT_EQ(batch[0].switched, single.switched);
  EXPECT_EQ(batch[1].switched, flipped.switched);
  ASSERT_EQ(batch[0].mkpts0_f.sizes(), single.mkpts0_f.sizes());
  ASSERT_EQ(batch[1].mkpts1_f.sizes(), flipped.mkpts1_f.sizes());
  EXPECT_LT((batch[0].mkpts1_f - single.mkpts1_f).abs().max().item<float>(), 1e-3);
  EXPECT_LT((batch[1].mkpts0_f - flipped.mkpts0_f).abs().max().item<float>(), 1e-3);
}

INSTANTIATE_TEST_SUITE_P(Fixtures, ParityTest, ::testing::ValuesIn(kCases),
                         [](const ::testing::TestParamInfo<Case>& info) {
                           return std::string(info.param.name);
                         });

}  // namespace
}  // namespace rcm
