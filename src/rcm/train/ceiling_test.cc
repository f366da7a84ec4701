#include "rcm/train/ceiling.h"

#include <gtest/gtest.h>

#include <memory>
#include <string>
#include <vector>

#include "rcm/train/checkpoint.h"
#include "rcm/train/homography_pairs.h"
#include "rcm/util/testing.h"
#include "rcm/train/test_photos.h"

namespace rcm {
namespace {

using testing::ExpectError;

class CeilingTest : public ::testing::Test {
 protected:
  void SetUp() override { torch::manual_seed(0); }
};

// Always the same pair.
class FixedPairSource : public PairSource {
 public:
  explicit FixedPairSource(TrainingPair pair) : pair_(std::move(pair)) {}
  int64_t size() const override { return 1; }
  TrainingPair Get(int64_t, at::Generator&) const override { return pair_; }
  std::string Describe() const override { return "fixed pair"; }

 private:
  TrainingPair pair_;
};

// Two blank 96×96 images; image 1 shows the centre of image 0 zoomed 3×
// (x1 = 3·x0 − 2·47.5), or the reverse when `zoom_in_image0`.
TrainingPair ZoomPair(bool zoom_in_image0) {
  const double c = 47.5;
  auto H = torch::tensor({3.0, 0.0, -2 * c, 0.0, 3.0, -2 * c, 0.0, 0.0, 1.0}, torch::kDouble)
               .view({3, 3});
  if (zoom_in_image0) H = torch::inverse(H);
  TrainingPair p;
  p.image0 = torch::zeros({1, 96, 96});
  p.image1 = torch::zeros({1, 96, 96});
  p.geometry = PairGeometry::FromHomography(H, {96, 96}, {96, 96});
  p.name = zoom_in_image0 ? "zoom_in_0" : "zoom_in_1";
  return p;
}

at::Generator Gen() { return at::make_generator<at::CPUGeneratorImpl>(7); }

TEST_F(CeilingTest, TwoKeypointsInOneCellCountTwiceManyToOneAndOnceOneToOne) {
  const auto H = torch::eye(3, torch::kDouble);
  const auto geometry = PairGeometry::FromHomography(H, {64, 64}, {64, 64});
  // (8, 8) and (9, 9) both have grid point (8, 8); (24, 24) its own.
  const auto kp0 = torch::tensor({8.f, 8.f, 9.f, 9.f, 24.f, 24.f}).view({3, 2});
  const auto kp1 = torch::tensor({40.f, 40.f}).view({1, 2});
  const PairMatchCounts c = CountPairMatches(geometry, kp0, kp1, {64, 64}, {64, 64}, 8, Gen());
  EXPECT_EQ(c.many_to_one[0], 3);
  EXPECT_EQ(c.one_to_one[0], 2);
  EXPECT_EQ(c.many_to_one[1], 1);
  EXPECT_EQ(c.one_to_one[1], 1);
  // Stride 16: all three lie within 8·√2 px of a grid point.
  const PairMatchCounts c16 = CountPairMatches(geometry, kp0, kp1, {64, 64}, {64, 64}, 16, Gen());
  EXPECT_EQ(c16.many_to_one[0], 3);
  EXPECT_LE(c16.one_to_one[0], 3);
}

TEST_F(CeilingTest, KeypointsOutsideTheTargetDoNotCount) {
  // A shift by 32 px to the right: image-0 points at x > 31 leave image 1.
  const auto H =
      torch::tensor({1.0, 0.0, 32.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0}, torch::kDouble).view({3, 3});
  const auto geometry = PairGeometry::FromHomography(H, {64, 64}, {64, 64});
  const auto kp0 = torch::tensor({8.f, 8.f, 48.f, 8.f}).view({2, 2});
  const PairMatchCounts c =
      CountPairMatches(geometry, kp0, torch::zeros({0, 2}), {64, 64}, {64, 64}, 8, Gen());
  EXPECT_EQ(c.many_to_one[0], 1);
  EXPECT_EQ(c.one_to_one[0], 1);
  EXPECT_EQ(c.many_to_one[1], 0);  // no keypoints in image 1
}

TEST_F(CeilingTest, ZoomPairGainsFromSwitchingToTheZoomedInImage) {
  CeilingOptions o;
  o.num_pairs = 1;
  o.keypoints = CeilingKeypoints::kGrid;  // 11 × 11 points at 4, 12, ..., 84
  const CeilingCounts c = CountGroundTruthMatches(FixedPairSource(ZoomPair(false)), o);
  ASSERT_EQ(c.pairs.size(), 1u);
  const CeilingPair& p = c.pairs[0];
  EXPECT_EQ(p.keypoints[0], 121);
  EXPECT_FALSE(p.scale_known);  // from the switch label
  ASSERT_TRUE(p.switch_label.has_value());
  EXPECT_TRUE(*p.switch_label);
  EXPECT_TRUE(p.switched);
  EXPECT_NEAR(p.scale, 3.0, 1e-6);
  // No switch: the 4 × 4 image-0 points in the central third spread 24 px
  // apart in image 1, one per cell.
  EXPECT_EQ(p.matches[kManyToOne][kSourceImage0], 16);
  EXPECT_EQ(p.matches[kOneToOne][kSourceImage0], 16);
  // Switch: all 121 image-1 points land in image 0's central third, 8/3 px
  // apart; one-to-one keeps one per cell (4 × 4 cells).
  EXPECT_EQ(p.matches[kManyToOne][kSourceLargerScale], 121);
  EXPECT_EQ(p.matches[kOneToOne][kSourceLargerScale], 16);
  EXPECT_NEAR(c.all.Ratio(kManyToOne, kSourceLargerScale), 121.0 / 16, 1e-12);
  EXPECT_NEAR(c.all.Ratio(kOneToOne, kSourceLargerScale), 1.0, 1e-12);
  EXPECT_DOUBLE_EQ(c.all.Mean(kManyToOne, kSourceLargerScale), 121.0);
  // Zoom 3 falls in the 2–4× bin.
  ASSERT_EQ(c.bins.size(), 3u);
  EXPECT_EQ(c.bins[0].pairs, 0);
  EXPECT_EQ(c.bins[1].pairs, 1);
  EXPECT_EQ(c.bins[2].pairs, 0);
  EXPECT_EQ(c.bins[0].Label(), "<2×");
  EXPECT_EQ(c.bins[1].Label(), "2–4×");
  EXPECT_EQ(c.bins[2].Label(), "≥4×");
  EXPECT_EQ(c.all.Label(), "all");
}

TEST_F(CeilingTest, NoGainWhenImage0IsAlreadyTheZoomedInOne) {
  CeilingOptions o;
  o.num_pairs = 2;  // the same pair twice
  o.keypoints = CeilingKeypoints::kGrid;
  const CeilingCounts c = CountGroundTruthMatches(FixedPairSource(ZoomPair(true)), o);
  EXPECT_EQ(c.all.pairs, 2);
  EXPECT_FALSE(c.pairs[0].switched);
  EXPECT_NEAR(c.pairs[0].scale, 1.0 / 3, 1e-6);
  for (int r = 0; r < 2; ++r) {
    EXPECT_EQ(c.all.matches[r][kSourceImage0], c.all.matches[r][kSourceLargerScale]);
  }
  EXPECT_EQ(c.all.matches[kManyToOne][kSourceImage0], 2 * 121);
  EXPECT_EQ(c.all.matches[kOneToOne][kSourceImage0], 2 * 16);
}

using testing::SmoothPhoto;

std::shared_ptr<HomographyPairSource> SmallSource(int size) {
  auto pack = std::make_shared<PhotoPack>();
  for (int i = 0; i < 2; ++i) {
    PackedPhoto p;
    p.name = "photo_" + std::to_string(i) + ".png";
    p.pixels = SmoothPhoto(360, 480, 12, 10 + i);
    pack->photos.push_back(p);
  }
  HomographyPairOptions o;
  o.width = size;
  o.height = size;
  o.max_scale = 4.0;
  return std::make_shared<HomographyPairSource>(pack, o);
}

TEST_F(CeilingTest, HomographyPairsWithCornerKeypoints) {
  const auto source = SmallSource(128);
  CeilingOptions o;
  o.num_pairs = 4;
  o.max_keypoints = 200;
  const CeilingCounts c = CountGroundTruthMatches(*source, o);
  ASSERT_EQ(c.pairs.size(), 4u);
  EXPECT_EQ(c.all.pairs, 4);
  int64_t binned = 0;
  for (const auto& b : c.bins) binned += b.pairs;
  EXPECT_EQ(binned, 4);
  for (const auto& p : c.pairs) {
    EXPECT_TRUE(p.scale_known);
    EXPECT_EQ(p.switched, p.scale > 1);
    EXPECT_GT(p.keypoints[0], 0);
    EXPECT_LE(p.keypoints[0], 200);
    for (int v = 0; v < 2; ++v) {
      EXPECT_LE(p.matches[kOneToOne][v], p.matches[kManyToOne][v]);
      EXPECT_LE(p.matches[kManyToOne][v], p.keypoints[v == 0 ? 0 : (p.switched ? 1 : 0)]);
    }
    if (!p.switched) {
      EXPECT_EQ(p.matches[kManyToOne][0], p.matches[kManyToOne][1]);
      EXPECT_EQ(p.matches[kOneToOne][0], p.matches[kOneToOne][1]);
    }
  }
  EXPECT_GT(c.all.matches[kManyToOne][kSourceLargerScale], 0);
  // Topped up with random points to a fixed count, as in training.
  CeilingOptions padded = o;
  padded.pad_keypoints_to = 300;
  const CeilingCounts p = CountGroundTruthMatches(*source, padded);
  for (const auto& q : p.pairs) EXPECT_EQ(q.keypoints[0], 300);
  // Reproducible: the same seed draws the same pairs.
  const CeilingCounts again = CountGroundTruthMatches(*source, o);
  EXPECT_EQ(again.all.matches[kManyToOne][kSourceLargerScale],
            c.all.matches[kManyToOne][kSourceLargerScale]);
  EXPECT_EQ(again.pairs[3].scale, c.pairs[3].scale);
}

TEST_F(CeilingTest, BadOptionsNameTheField) {
  const FixedPairSource source(ZoomPair(false));
  auto run = [&](auto edit, const std::string& field) {
    CeilingOptions o;
    o.num_pairs = 1;
    edit(o);
    ExpectError([&] { CountGroundTruthMatches(source, o); }, field);
  };
  run([](CeilingOptions& o) { o.num_pairs = 0; }, "num_pairs");
  run([](CeilingOptions& o) { o.coarse_stride = -8; }, "coarse_stride");
  run([](CeilingOptions& o) { o.max_keypoints = 0; }, "max_keypoints");
  run([](CeilingOptions& o) { o.grid_step = 0; }, "grid_step");
  run([](CeilingOptions& o) { o.pad_keypoints_to = -1; }, "pad_keypoints_to");
  run([](CeilingOptions& o) { o.scale_bin_edges = {4, 2}; }, "scale_bin_edges");
  run([](CeilingOptions& o) { o.scale_bin_edges = {1}; }, "scale_bin_edges");
  run([](CeilingOptions& o) { o.corners.relative_threshold = 2; }, "relative_threshold");
  run([](CeilingOptions& o) { o.keypoints = CeilingKeypoints::kModel; }, "needs a model");
  ExpectError([] { ParseCeilingKeypoints("sift"); }, "corners, grid or model");
  EXPECT_EQ(ParseCeilingKeypoints(CeilingKeypointsName(CeilingKeypoints::kGrid)),
            CeilingKeypoints::kGrid);
  ModelCeilingOptions m;
  m.precision_px = 0;
  ExpectError([&] { m.Check(); }, "precision_px");
  m = ModelCeilingOptions();
  m.num_pairs = -1;
  ExpectError([&] { m.Check(); }, "num_pairs");
}

TEST_F(CeilingTest, ModelSettingsAreConsistent) {
  RcmModel model{ModelConfig(Variant::kRcmLite)};  // random weights
  const auto source = SmallSource(64);
  ModelCeilingOptions o;
  o.num_pairs = 2;
  o.inference.match_threshold = 0;  // every keypoint is a match: something to count
  o.inference.max_keypoints = 64;
  const ModelCeiling m = EvaluateModelCeiling(*model, *source, o);
  EXPECT_EQ(m.pairs, 2);
  EXPECT_EQ(m.switch_known, 2);
  EXPECT_LE(m.switch_known_2to6, m.switch_known);
  EXPECT_LE(m.switch_right_2to6, m.switch_known_2to6);
  for (int s = 0; s < 3; ++s) {
    const auto& many = m.stats[s][kManyToOne];
    const auto& one = m.stats[s][kOneToOne];
    EXPECT_GT(many.matches, 0) << CeilingSwitchName(static_cast<CeilingSwitch>(s));
    EXPECT_LE(one.matches, many.matches);
    EXPECT_LE(one.correct, one.matches);
    EXPECT_LE(many.correct, many.matches);
    EXPECT_LE(one.correct, many.correct);
    // One-to-one: at most one match per target cell (4 × 4 cells at 64 px, stride 16).
    EXPECT_LE(one.matches, 16 * m.pairs);
    EXPECT_GE(one.matches, 1);
  }
  // "on" is "off" for unswitched pairs and "flipped" is "off" for switched ones.
  if (m.switched == 0) {
    EXPECT_EQ(m.stats[kSwitcherOn][kManyToOne].matches, m.stats[kSwitcherOff][kManyToOne].matches);
  } else if (m.switched == m.pairs) {
    EXPECT_EQ(m.stats[kSwitcherFlipped][kManyToOne].matches,
              m.stats[kSwitcherOff][kManyToOne].matches);
  }
  // The model's own keypoints for the GT count.
  CeilingOptions c;
  c.num_pairs = 1;
  c.keypoints = CeilingKeypoints::kModel;
  c.coarse_stride = 16;
  c.max_keypoints = 50;
  const CeilingCounts counts = CountGroundTruthMatches(*source, c, model.get());
  EXPECT_GT(counts.pairs[0].keypoints[0], 0);
  EXPECT_LE(counts.pairs[0].keypoints[0], 50);
}

TEST_F(CeilingTest, LoadsWeightsAndTrainingCheckpoints) {
  const auto dir = testing::TempDir("ceiling");
  RcmModel model{ModelConfig(Variant::kRcmLite)};
  NamedParameters named;
  std::vector<torch::Tensor> params;
  for (const auto& kv : model->named_parameters()) {
    named.emplace_back(kv.key(), kv.value());
    params.push_back(kv.value());
  }
  torch::optim::AdamW optimizer(params);
  CheckpointInfo info;
  info.step = 3;
  const std::string ckpt = (dir / "step_00000003.safetensors").string();
  SaveCheckpoint(ckpt, *model, named, optimizer, info);
  const RcmModel from_ckpt = LoadRcmModel(ckpt);
  EXPECT_TRUE(from_ckpt->config.lite());
  EXPECT_TRUE(torch::equal(from_ckpt->dustbin, model->dustbin));
  const std::string weights = (dir / "w.safetensors").string();
  ExportWeights(weights, *model);
  const RcmModel from_weights = LoadRcmModel(weights);
  EXPECT_TRUE(torch::allclose(from_weights->dustbin, model->dustbin, 1e-2, 1e-3));
  ExpectError([&] { LoadRcmModel((dir / "none.safetensors").string()); },
              "cannot open weights file");
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace rcm
