#include "rcm/train/descriptor_trainer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "rcm/io/safetensors.h"
#include "rcm/train/synthetic_pair_source.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

std::shared_ptr<const PairSource> TinyPairs(int64_t items = 2) {
  SyntheticPairOptions o;
  o.height = 64;
  o.width = 64;
  o.items = items;
  return std::make_shared<SyntheticPairSource>(o);
}

DescriptorStageOptions TinyOptions(const std::string& dir) {
  DescriptorStageOptions o;
  TrainerOptions& t = o.trainer;
  t.output_dir = dir;
  t.steps = 8;
  t.batch_size = 2;
  t.lr = 1e-3;
  t.warmup_steps = 0;
  t.max_keypoints = 48;
  t.pad_keypoints_to = 0;
  t.validate_every = 0;
  t.validation_pairs = 2;
  t.workers = 0;
  t.progress = false;
  t.seed = 5;
  o.assignment_temperatures = {0.1, 0.02};
  return o;
}

// A fixed teacher: a random 1×1 "feature" of the gray value and its gradients, normalised.
torch::Tensor FakeTeacher(const torch::Tensor& images) {
  namespace F = torch::nn::functional;
  auto g = at::detail::createCPUGenerator(9);
  const auto w = torch::randn({128, 1, 3, 3}, g);
  return F::normalize(F::conv2d(images, w, F::Conv2dFuncOptions().padding(1)),
                      F::NormalizeFuncOptions().dim(1));
}

class DescriptorTrainerTest : public testing::TempDirTest {
 protected:
  void SetUp() override {
    torch::set_num_threads(1);
    TempDirTest::SetUp();
  }
};

Batch TinyBatch(const PairSource& source) {
  at::Generator g = at::detail::createCPUGenerator(0);
  return CollatePairs({source.Get(0, g), source.Get(1, g)}, 16);
}

TEST_F(DescriptorTrainerTest, GtLossFallsAndOnlyTheDescriptorPartsMove) {
  const auto pairs = TinyPairs();
  DescriptorTrainer trainer(TinyOptions(Dir("run")), pairs, nullptr);
  const auto before = StateDict(*trainer.model());
  const Batch batch = TinyBatch(*pairs);
  std::vector<double> losses;
  for (int i = 0; i < 10; ++i) {
    const DescriptorStepStats s = trainer.Step(batch);
    ASSERT_TRUE(std::isfinite(s.loss));
    EXPECT_GT(s.gt_matches, 0);
    losses.push_back(s.loss_gt);
  }
  std::printf("gt loss: first %.4f, last %.4f\n", losses.front(), losses.back());
  EXPECT_LT(losses.back(), 0.8 * losses.front());
  const auto after = StateDict(*trainer.model());
  auto moved = [&](const std::string& key) { return !torch::equal(before.at(key), after.at(key)); };
  EXPECT_TRUE(moved("extractor.convDb.weight"));
  EXPECT_TRUE(moved("extractor.merge_c.weight"));
  EXPECT_TRUE(moved("extractor.lin2.weight"));
  EXPECT_FALSE(moved("extractor.conv8b.weight"));   // the decoder only with train_decoder
  EXPECT_TRUE(moved("extractor.scale.12.weight"));  // the switcher trains beside them
  EXPECT_FALSE(moved("extractor.conv1a.weight"));   // the base does not
  EXPECT_FALSE(moved("extractor.convPb.weight"));
  EXPECT_FALSE(moved("gnn.self_layers.0.ffn.3.weight"));
  EXPECT_FALSE(moved("assign.assign_attn.proj.weight"));
}

TEST_F(DescriptorTrainerTest, DistillationLossFalls) {
  const auto pairs = TinyPairs();
  auto o = TinyOptions(Dir("run"));
  o.gt_weight = 0;
  o.distill_weight = 1;
  o.switch_weight = 0;
  DescriptorTrainer trainer(o, pairs, nullptr, FakeTeacher);
  const Batch batch = TinyBatch(*pairs);
  const double first = trainer.Step(batch).loss_distill;
  double last = first;
  for (int i = 0; i < 12; ++i) last = trainer.Step(batch).loss_distill;
  std::printf("distillation loss: first %.4f, last %.4f\n", first, last);
  EXPECT_LT(last, 0.7 * first);
}

TEST_F(DescriptorTrainerTest, RunOnCachedPairsWritesAnInitialisedModelThatLoads) {
  auto o = TinyOptions(Dir("run"));
  o.distill_weight = 0.5;
  o.cached_pairs = 3;  // also checks the cached encoder against Forward
  DescriptorTrainer trainer(o, TinyPairs(), TinyPairs(), FakeTeacher);
  const DescriptorStageResult r = trainer.Run();
  EXPECT_EQ(r.steps, 8);
  EXPECT_EQ(r.validation.pairs, 2);
  EXPECT_EQ(r.validation.assign_matches.size(), 2u);
  EXPECT_EQ(r.validation.mapped_matches.size(), 2u);
  for (const char* f : {"log.csv", "loss_curve.svg", "stage.json", "model.safetensors",
                        "distill_map.safetensors"}) {
    EXPECT_TRUE(fs::exists(Dir(std::string("run/") + f))) << f;
  }
  RcmModel model = LoadRcmModel(r.model_path);
  EXPECT_FLOAT_EQ(model->assign->assign_attn->temp.item<float>(),
                  static_cast<float>(r.chosen_temperature));
  EXPECT_EQ(model->gnn->named_parameters()["self_layers.0.ffn.3.weight"].abs().sum().item<float>(),
            0.0f);
  // Trained on the cache: lin1/lin2 at zero (d1, d2 were not computed).
  EXPECT_EQ(model->extractor->lin2->weight.abs().sum().item<float>(), 0.0f);
}

TEST_F(DescriptorTrainerTest, RefusesBadOptionsAndAFullFolder) {
  auto o = TinyOptions(Dir("run"));
  o.distill_weight = 1;
  testing::ExpectError([&] { DescriptorTrainer(o, TinyPairs(), nullptr); }, "teacher");
  o.distill_weight = 0;
  o.gt_weight = 0;
  testing::ExpectError([&] { DescriptorTrainer(o, TinyPairs(), nullptr); }, "both weights are 0");
  fs::create_directories(Dir("full"));
  std::ofstream(Dir("full/keep.txt")) << "x";
  auto f = TinyOptions(Dir("full"));
  testing::ExpectError([&] { DescriptorTrainer(f, TinyPairs(), nullptr); }, "not empty");
  EXPECT_TRUE(fs::exists(Dir("full/keep.txt")));
}

}  // namespace
}  // namespace rcm
