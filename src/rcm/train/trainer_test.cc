#include "rcm/train/trainer.h"

#include <ATen/autocast_mode.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <utility>

#include "rcm/io/safetensors.h"
#include "rcm/model/extractor_base.h"
#include "rcm/train/synthetic_pair_source.h"
#include "rcm/util/check.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

std::shared_ptr<const PairSource> TinyPairs(int64_t items = 2, bool fixed = true) {
  SyntheticPairOptions o;
  o.height = 64;
  o.width = 64;
  o.items = items;
  o.fixed_items = fixed;
  return std::make_shared<SyntheticPairSource>(o);
}

// A few-second configuration: RCM on 64×64 pairs, a handful of keypoints.
TrainerOptions TinyOptions(const std::string& dir) {
  TrainerOptions o;
  o.output_dir = dir;
  o.steps = 6;
  o.batch_size = 2;
  o.lr = 1e-3;
  o.warmup_steps = 0;
  o.max_keypoints = 48;
  o.pad_keypoints_to = 48;
  o.fine_sampling.min_gt_pad = 16;
  o.checkpoint_every = 0;
  o.validate_every = 0;
  o.workers = 1;
  o.progress = false;
  o.seed = 3;
  return o;
}

class TrainerTest : public testing::TempDirTest {
 protected:
  void SetUp() override {
    torch::set_num_threads(1);
    TempDirTest::SetUp();
  }
};

TEST(TrainerOptionsTest, ScheduleWarmsUpThenDecaysToTheFloor) {
  TrainerOptions o;
  o.steps = 110;
  o.warmup_steps = 10;
  o.lr = 1e-3;
  o.final_lr_ratio = 0.1;
  EXPECT_DOUBLE_EQ(LearningRateAt(o, 0), 1e-4);
  EXPECT_DOUBLE_EQ(LearningRateAt(o, 9), 1e-3);
  EXPECT_DOUBLE_EQ(LearningRateAt(o, 10), 1e-3);
  EXPECT_NEAR(LearningRateAt(o, 10 + 99 / 2.0), 0.55e-3, 1e-5);
  EXPECT_DOUBLE_EQ(LearningRateAt(o, 109), 1e-4);
  for (int64_t s = 11; s < 110; ++s) EXPECT_LE(LearningRateAt(o, s), LearningRateAt(o, s - 1));
}

TEST(TrainerOptionsTest, JsonRoundTripAndCompatibility) {
  TrainerOptions o;
  o.output_dir = "x";
  o.variant = Variant::kRcmLite;
  o.lr = 3e-4;
  o.freeze_extractor = false;
  o.loss.coarse_type = CoarseLossType::kNll;
  o.loss.detector_weight = 0.5;
  o.detector_labels.relative_threshold = 0.02;
  o.fine_sampling.min_gt_pad = 17;
  const TrainerOptions back = TrainerOptions::FromJson(o.ToJson());
  EXPECT_EQ(back.ToJson(), o.ToJson());
  EXPECT_EQ(back.variant, Variant::kRcmLite);
  EXPECT_EQ(back.output_dir, "x");
  EXPECT_DOUBLE_EQ(back.lr, 3e-4);
  EXPECT_FALSE(back.freeze_extractor);
  EXPECT_EQ(back.loss.coarse_type, CoarseLossType::kNll);
  EXPECT_DOUBLE_EQ(back.loss.detector_weight, 0.5);
  EXPECT_DOUBLE_EQ(back.detector_labels.relative_threshold, 0.02);
  EXPECT_EQ(back.fine_sampling.min_gt_pad, 17);
  // Fields a file lacks keep their defaults; nested groups may be partial.
  const TrainerOptions partial =
      TrainerOptions::FromJson(R"({"steps": 12, "loss": {"fine_weight": 2.5}})");
  EXPECT_EQ(partial.steps, 12);
  EXPECT_DOUBLE_EQ(partial.loss.fine_weight, 2.5);
  EXPECT_DOUBLE_EQ(partial.loss.focal_alpha, TrainerOptions().loss.focal_alpha);
  EXPECT_EQ(partial.batch_size, TrainerOptions().batch_size);
  EXPECT_THROW(TrainerOptions::FromJson(R"({"steps": "many"})"), Error);
  EXPECT_EQ(back.FirstIncompatibleField(o), "");
  TrainerOptions longer = o;
  longer.steps = 5 * o.steps;
  longer.workers = 7;
  EXPECT_EQ(longer.FirstIncompatibleField(o), "");
  TrainerOptions other = o;
  other.seed = 9;
  EXPECT_EQ(other.FirstIncompatibleField(o), "seed");
  TrainerOptions labels = o;
  labels.detector_labels.nms_radius = 2;
  EXPECT_EQ(labels.FirstIncompatibleField(o), "detector_labels");
  // The precision travels by name and a run is resumed only in its own.
  TrainerOptions bf16 = o;
  bf16.precision = Precision::kBFloat16;
  EXPECT_EQ(TrainerOptions::FromJson(bf16.ToJson()).precision, Precision::kBFloat16);
  EXPECT_EQ(bf16.FirstIncompatibleField(o), "precision");
  EXPECT_THROW(TrainerOptions::FromJson(R"({"precision": "fp8"})"), Error);
}

TEST(TrainerOptionsTest, CheckNamesTheBadField) {
  TrainerOptions o;
  EXPECT_THROW(o.Check(), Error);  // no output folder
  o.output_dir = "x";
  o.Check();
  o.pad_keypoints_to = 2048;
  try {
    o.Check();
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("pad_keypoints_to"), std::string::npos);
  }
  o = TrainerOptions();
  o.output_dir = "x";
  o.device = "gpu7";
  EXPECT_THROW(o.Check(), Error);
  // A detector loss with a frozen detector could not train anything.
  o = TrainerOptions();
  o.output_dir = "x";
  o.loss.detector_weight = 1;
  testing::ExpectError([&] { o.Check(); }, "freeze_extractor");
  o.freeze_extractor = false;
  o.Check();
}

// He initialisation keeps the image in the encoder's output: with
// LibTorch's default initialisation the spatial variation of x3 collapses
// (the reason the detector could not learn from scratch).
TEST(TrainerInitTest, HeInitialisationKeepsTheSignalThroughTheEncoder) {
  torch::manual_seed(0);
  torch::NoGradGuard no_grad;
  const auto image = torch::rand({1, 1, 64, 64});
  auto spread = [&](RcmModelImpl& m) {
    const auto f = m.extractor->Forward(image, 4);
    // Variation of the detector logits across cells, relative to their size.
    return (f.logits.std(/*dim=*/{2, 3}).mean() / f.logits.abs().mean()).item<double>();
  };
  RcmModel plain{ModelConfig(Variant::kRcm)};
  RcmModel he{ModelConfig(Variant::kRcm)};
  InitializeExtractorForTraining(*he);
  const double a = spread(*plain), b = spread(*he);
  std::printf("logit spread across cells: default init %.3g, He init %.3g\n", a, b);
  EXPECT_GT(b, 10 * a);
}

// The detector learns the corner labels (issue 4, "the detector"): with the
// extractor trained and the detector term on, loss_d falls from log(65) and
// is logged.
TEST_F(TrainerTest, DetectorLossFallsWhenTheDetectorTrains) {
  auto o = TinyOptions(Dir("run"));
  o.steps = 10;
  o.freeze_extractor = false;
  o.loss.detector_weight = 1.0;
  Trainer trainer(o, TinyPairs());
  const TrainResult r = trainer.Run();
  ASSERT_EQ(r.steps.size(), 10u);
  EXPECT_GT(r.steps[0].loss_d, 0.7 * std::log(65.0));  // about log(65): no corner known yet
  const double last = (r.steps[7].loss_d + r.steps[8].loss_d + r.steps[9].loss_d) / 3;
  std::printf("detector loss: first %.4f, last three %.4f\n", r.steps[0].loss_d, last);
  EXPECT_LT(last, 0.7 * r.steps[0].loss_d);
  const auto csv = ReadCsv(Dir("run/log.csv"));
  ASSERT_EQ(csv.rows.size(), 10u);
  EXPECT_NE(std::find(csv.columns.begin(), csv.columns.end(), "loss_d"), csv.columns.end());
}

// The CI training test: a few steps on two tiny pairs, loss going down.
TEST_F(TrainerTest, LossFallsOnAFewPairs) {
  auto o = TinyOptions(Dir("run"));
  o.steps = 12;
  Trainer trainer(o, TinyPairs());
  const TrainResult r = trainer.Run();
  ASSERT_EQ(r.steps.size(), 12u);
  for (const auto& s : r.steps) {
    ASSERT_TRUE(std::isfinite(s.loss));
    EXPECT_FALSE(s.skipped);
    EXPECT_GT(s.gt_matches, 0);
  }
  const double first = (r.steps[0].loss + r.steps[1].loss) / 2;
  const double last = (r.steps[9].loss + r.steps[10].loss + r.steps[11].loss) / 3;
  std::printf("loss: first %.4f, last three %.4f\n", first, last);
  EXPECT_LT(last, 0.8 * first);
  EXPECT_TRUE(fs::exists(Dir("run/log.csv")));
  EXPECT_TRUE(fs::exists(Dir("run/loss_curve.svg")));
  EXPECT_TRUE(fs::exists(Dir("run/run.json")));
  EXPECT_EQ(fs::path(r.last_checkpoint).filename(), "step_00000012.safetensors");
  EXPECT_EQ(ReadCsv(Dir("run/log.csv")).rows.size(), 12u);
}

// bf16 steps (autocast): the same batches give losses close to float32's,
// the loss still falls, the weights stay float32, and autocast is off again
// after each step (no global state left changed).
TEST_F(TrainerTest, BFloat16StepsFollowFloat32AndRestoreAutocast) {
  auto o = TinyOptions(Dir("fp32"));
  o.steps = 12;
  Trainer fp32(o, TinyPairs());
  const TrainResult a = fp32.Run();
  o.output_dir = Dir("bf16");
  o.precision = Precision::kBFloat16;
  Trainer bf16(o, TinyPairs());
  const TrainResult b = bf16.Run();
  EXPECT_FALSE(at::autocast::is_cpu_enabled());
  ASSERT_EQ(a.steps.size(), 12u);
  ASSERT_EQ(b.steps.size(), 12u);
  for (size_t i = 0; i < b.steps.size(); ++i) {
    ASSERT_TRUE(std::isfinite(b.steps[i].loss)) << "step " << i;
    EXPECT_FALSE(b.steps[i].skipped);
  }
  // The first step sees the same weights and batch: bf16 rounding only.
  EXPECT_NEAR(b.steps[0].loss, a.steps[0].loss, 0.05 * a.steps[0].loss);
  const double first = (b.steps[0].loss + b.steps[1].loss) / 2;
  const double last = (b.steps[9].loss + b.steps[10].loss + b.steps[11].loss) / 3;
  std::printf("bf16 loss: first %.4f (fp32 %.4f), last three %.4f\n", b.steps[0].loss,
              a.steps[0].loss, last);
  EXPECT_LT(last, 0.8 * first);
  for (const auto& p : bf16.model()->parameters()) EXPECT_EQ(p.scalar_type(), torch::kFloat);
}

// Stop after K steps, resume in a new Trainer, train M more: the same losses
// (bitwise) as one uninterrupted K+M run.
TEST_F(TrainerTest, ResumeIsExact) {
  auto o = TinyOptions(Dir("full"));
  o.steps = 5;
  std::vector<double> full;
  {
    Trainer t(o, TinyPairs(3));
    for (const auto& s : t.Run().steps) full.push_back(s.loss);
  }
  auto a = TinyOptions(Dir("split"));
  a.steps = 5;
  a.checkpoint_every = 2;
  std::vector<double> split;
  {
    Trainer t(a, TinyPairs(3));
    for (const auto& s : t.Run(/*stop_at=*/2).steps) split.push_back(s.loss);
  }
  a.resume = true;
  {
    auto b = a;
    b.workers = 0;  // other worker counts: the same data
    Trainer t(b, TinyPairs(3));
    EXPECT_EQ(t.step(), 2);
    for (const auto& s : t.Run(3).steps) split.push_back(s.loss);
  }
  {
    auto b = a;
    b.workers = 3;
    Trainer t(b, TinyPairs(3));
    EXPECT_EQ(t.step(), 3);
    for (const auto& s : t.Run().steps) split.push_back(s.loss);
  }
  ASSERT_EQ(split.size(), full.size());
  for (size_t i = 0; i < full.size(); ++i) EXPECT_EQ(split[i], full[i]) << "step " << i + 1;
  // The log holds each step once.
  const CsvTable log = ReadCsv(Dir("split/log.csv"));
  ASSERT_EQ(log.rows.size(), 5u);
  EXPECT_EQ(log.rows.back()[log.Column("step")], "5");
  // Only the newest checkpoints are kept, `latest` names the last.
  EXPECT_TRUE(fs::exists(Dir("split/checkpoints/step_00000005.safetensors")));
  EXPECT_EQ(ReadCheckpointInfo(*CheckpointDir(Dir("split/checkpoints"), 3).Latest()).step, 5);
}

// The model's weights before and after `t.Run()`.
std::pair<std::map<std::string, torch::Tensor>, std::map<std::string, torch::Tensor>>
WeightsAroundRun(Trainer& t) {
  auto before = StateDict(*t.model());
  t.Run();
  return {std::move(before), StateDict(*t.model())};
}

TEST_F(TrainerTest, FrozenExtractorGetsNoGradientAndDoesNotMove) {
  auto o = TinyOptions(Dir("frozen"));
  o.steps = 2;
  Trainer t(o, TinyPairs());
  const auto [before, after] = WeightsAroundRun(t);
  int frozen = 0, moved = 0;
  for (const auto& kv : t.model()->named_parameters()) {
    const bool is_frozen = kv.key().rfind("extractor.conv1a", 0) == 0 ||
                           kv.key().rfind("extractor.convDb", 0) == 0 ||
                           kv.key().rfind("extractor.convPb", 0) == 0;
    if (is_frozen) {
      ++frozen;
      EXPECT_FALSE(kv.value().requires_grad()) << kv.key();
      EXPECT_FALSE(kv.value().grad().defined()) << kv.key();
      EXPECT_TRUE(torch::equal(before.at(kv.key()), after.at(kv.key()))) << kv.key();
    } else if (!torch::equal(before.at(kv.key()), after.at(kv.key()))) {
      ++moved;
    }
  }
  EXPECT_EQ(frozen, 6);
  EXPECT_GT(moved, 50);
  for (const auto& np : t.trained_parameters()) {
    EXPECT_EQ(np.first.find("extractor.conv4b"), std::string::npos);
  }

  auto f = TinyOptions(Dir("unfrozen"));
  f.steps = 1;
  f.freeze_extractor = false;
  Trainer u(f, TinyPairs());
  const auto w0 = u.model()->named_parameters()["extractor.conv1a.weight"].clone();
  u.Run();
  EXPECT_FALSE(torch::equal(w0, u.model()->named_parameters()["extractor.conv1a.weight"]));
}

// --freeze: named parts keep their weights, the rest trains; a prefix that
// names nothing is refused with its name.
TEST_F(TrainerTest, FrozenPrefixesDoNotMoveAndUnknownOnesAreRefused) {
  auto o = TinyOptions(Dir("frozen_prefixes"));
  o.steps = 2;
  o.frozen_prefixes = {"gnn", "extractor.up3"};
  Trainer t(o, TinyPairs());
  const auto [before, after] = WeightsAroundRun(t);
  int frozen = 0, moved = 0;
  for (const auto& kv : t.model()->named_parameters()) {
    const std::string& name = kv.key();
    // "gnn" is a whole first component: gnn_fine still trains.
    if (name.rfind("gnn.", 0) == 0 || name.rfind("extractor.up3.", 0) == 0) {
      ++frozen;
      EXPECT_FALSE(kv.value().requires_grad()) << name;
      EXPECT_TRUE(torch::equal(before.at(name), after.at(name))) << name;
    } else if (!torch::equal(before.at(name), after.at(name))) {
      ++moved;
      if (name.rfind("gnn_fine.", 0) == 0) {
        EXPECT_TRUE(kv.value().requires_grad()) << name;
      }
    }
  }
  EXPECT_GT(frozen, 50);
  EXPECT_GT(moved, 20);
  for (const auto& np : t.trained_parameters()) EXPECT_NE(np.first.rfind("gnn.", 0), 0u);
  // The prefixes travel in run.json: a resume with other ones is refused.
  EXPECT_EQ(TrainerOptions::FromJson(o.ToJson()).frozen_prefixes, o.frozen_prefixes);
  auto other = o;
  other.frozen_prefixes = {"gnn"};
  EXPECT_EQ(o.FirstIncompatibleField(other), "frozen_prefixes");

  auto bad = TinyOptions(Dir("bad_prefix"));
  bad.frozen_prefixes = {"gnn.self"};  // not at a '.' boundary of any name
  testing::ExpectError([&] { Trainer(bad, TinyPairs()); }, "frozen prefix 'gnn.self' names no parameter");
  bad.frozen_prefixes = {"extractor."};
  testing::ExpectError([&] { bad.Check(); }, "a frozen prefix must be");
  bad.frozen_prefixes = {"extractor", "gnn", "gnn_fine", "kenc", "assign", "dustbin", "down_proj",
                         "merge_feat"};
  testing::ExpectError([&] { Trainer(bad, TinyPairs()); }, "nothing left to train");
}

// freeze_norm_statistics: the BatchNorms' running statistics stay as they
// were while everything else trains; without it a step moves them.
TEST_F(TrainerTest, FrozenNormStatisticsDoNotMove) {
  for (const bool freeze : {false, true}) {
    auto o = TinyOptions(Dir(freeze ? "frozen_norm" : "moving_norm"));
    o.steps = 2;
    o.freeze_norm_statistics = freeze;
    Trainer t(o, TinyPairs());
    std::map<std::string, torch::Tensor> before;
    for (const auto& kv : t.model()->named_buffers()) before[kv.key()] = kv.value().clone();
    t.Run();
    int statistics = 0, moved = 0;
    for (const auto& kv : t.model()->named_buffers()) {
      if (kv.key().find("running_") == std::string::npos) continue;
      ++statistics;
      if (!torch::equal(before.at(kv.key()), kv.value())) ++moved;
    }
    EXPECT_GT(statistics, 0);
    EXPECT_EQ(moved, freeze ? 0 : statistics) << (freeze ? "frozen" : "updated");
    EXPECT_EQ(TrainerOptions::FromJson(o.ToJson()).freeze_norm_statistics, freeze);
  }
}

// A MagicPoint-like base (encoder + detector, no descriptor head) in RCM's
// names, written by the test: loaded, frozen; the descriptor head trains.
TEST_F(TrainerTest, PretrainedBaseIsLoadedAndFrozenAndTheDescriptorHeadTrains) {
  RcmModel donor{ModelConfig(Variant::kRcm)};
  std::map<std::string, torch::Tensor> base;
  for (const auto& kv : donor->named_parameters()) {
    for (const auto& m : kBaseEncoderDetectorModules) {
      if (kv.key().rfind("extractor." + m + ".", 0) == 0) base[kv.key()] = kv.value().detach() * 0.5;
    }
  }
  const std::string base_path = Dir("base.safetensors");
  WriteSafetensors(base_path, base);
  auto o = TinyOptions(Dir("frozen_base"));
  o.steps = 2;
  o.init_extractor = base_path;
  Trainer t(o, TinyPairs());
  EXPECT_EQ(t.base_modules(), kBaseEncoderDetectorModules);
  auto params = t.model()->named_parameters();
  for (const auto& kv : base) {
    EXPECT_TRUE(torch::equal(params[kv.first], kv.second)) << kv.first;  // loaded
  }
  const auto da = params["extractor.convDa.weight"].clone();
  t.Run();
  params = t.model()->named_parameters();
  for (const auto& kv : base) {
    EXPECT_FALSE(params[kv.first].requires_grad()) << kv.first;
    EXPECT_TRUE(torch::equal(params[kv.first], kv.second)) << kv.first;  // frozen
  }
  EXPECT_TRUE(params["extractor.convDa.weight"].requires_grad());
  EXPECT_FALSE(torch::equal(params["extractor.convDa.weight"], da));  // trained

  // Fine-tuned at a lower rate: a tiny ratio barely moves the base, the
  // rest moves as before (AdamW's first steps move each weight by ~lr).
  auto f = TinyOptions(Dir("finetuned_base"));
  f.steps = 1;
  f.init_extractor = base_path;
  f.freeze_extractor = false;
  f.weight_decay = 0;
  f.base_lr_ratio = 1e-3;
  Trainer u(f, TinyPairs());
  const auto w0 = u.model()->named_parameters()["extractor.conv2a.weight"].clone();
  const auto q0 = u.model()->named_parameters()["gnn.cross_layers.0.to_qk.weight"].clone();
  u.Run();
  const auto dw = (u.model()->named_parameters()["extractor.conv2a.weight"] - w0).abs().max();
  const auto dq =
      (u.model()->named_parameters()["gnn.cross_layers.0.to_qk.weight"] - q0).abs().max();
  EXPECT_GT(dw.item<double>(), 0);
  EXPECT_LT(dw.item<double>(), 2 * f.lr * f.base_lr_ratio);
  EXPECT_GT(dq.item<double>(), 0.5 * f.lr);
  // Resuming with the same base works; with a base of other parts it does not.
  f.resume = true;
  f.steps = 2;
  Trainer(f, TinyPairs()).Run();

  auto bad = TinyOptions(Dir("bad_base"));
  bad.init_extractor = Dir("missing.safetensors");
  testing::ExpectError([&] { Trainer(bad, TinyPairs()); }, "does not exist");
  bad.base_lr_ratio = 0;
  testing::ExpectError([&] { bad.Check(); }, "base_lr_ratio must be > 0");
}

TEST_F(TrainerTest, ExportedWeightsLoadForInference) {
  auto o = TinyOptions(Dir("run"));
  o.steps = 1;
  o.variant = Variant::kRcmLite;
  Trainer t(o, TinyPairs());
  t.Run();
  const std::string path = Dir("model.safetensors");
  t.ExportModel(path);
  const auto file = ReadSafetensors(path);
  EXPECT_EQ(file.metadata.at("variant"), "rcm-lite");
  const auto state = StateDict(*t.model());
  ASSERT_EQ(file.tensors.size(), state.size());
  for (const auto& kv : file.tensors) {
    ASSERT_TRUE(state.count(kv.first)) << kv.first;
    if (kv.second.is_floating_point()) {
      EXPECT_EQ(kv.second.scalar_type(), torch::kHalf);
    }
  }
  auto model = LoadRcmModel(path);
  EXPECT_EQ(model->config.variant, Variant::kRcmLite);
  // A buffer beyond F16's range stays float32 instead of becoming inf.
  {
    torch::NoGradGuard no_grad;
    t.model()->named_buffers()["extractor.up1.up.2.running_var"].fill_(1e6);
  }
  const std::string big = Dir("big.safetensors");
  t.ExportModel(big);
  const auto big_file = ReadSafetensors(big);
  EXPECT_EQ(big_file.tensors.at("extractor.up1.up.2.running_var").scalar_type(), torch::kFloat);
  EXPECT_EQ(big_file.tensors.at("extractor.up1.up.2.weight").scalar_type(), torch::kHalf);
  EXPECT_FLOAT_EQ(LoadRcmModel(big)->named_buffers()["extractor.up1.up.2.running_var"][0].item<float>(),
                  1e6f);
  const auto w = model->named_parameters()["gnn.cross_layers.0.to_qk.weight"];
  EXPECT_TRUE(torch::allclose(w, t.model()->named_parameters()["gnn.cross_layers.0.to_qk.weight"],
                              1e-3, 1e-3));
}

TEST_F(TrainerTest, RefusesToOverwriteAnotherRun) {
  auto o = TinyOptions(Dir("run"));
  o.steps = 1;
  { Trainer(o, TinyPairs()).Run(); }
  const auto log_before = fs::file_size(Dir("run/log.csv"));
  EXPECT_THROW(Trainer(o, TinyPairs()), Error);  // neither --resume nor --force
  auto other = o;
  other.resume = true;
  other.seed = 99;
  EXPECT_THROW(Trainer(other, TinyPairs()), Error);  // resume with other numbers
  other.variant = Variant::kRcmLite;
  other.seed = o.seed;
  EXPECT_THROW(Trainer(other, TinyPairs()), Error);
  EXPECT_EQ(fs::file_size(Dir("run/log.csv")), log_before);
  EXPECT_TRUE(fs::exists(Dir("run/checkpoints/step_00000001.safetensors")));

  // A folder of something else is refused even with --force / --resume.
  fs::create_directories(Dir("photos"));
  std::ofstream(Dir("photos/a.jpg")) << "x";
  auto p = o;
  p.output_dir = Dir("photos");
  p.force = true;
  EXPECT_THROW(Trainer(p, TinyPairs()), Error);
  p.resume = true;
  EXPECT_THROW(Trainer(p, TinyPairs()), Error);
  EXPECT_TRUE(fs::exists(Dir("photos/a.jpg")));

  // --force starts over.
  auto f = o;
  f.force = true;
  Trainer t(f, TinyPairs());
  EXPECT_EQ(t.step(), 0);
  EXPECT_FALSE(fs::exists(Dir("run/checkpoints/step_00000001.safetensors")));

  // An empty source is refused.
  class Empty : public PairSource {
   public:
    int64_t size() const override { return 0; }
    TrainingPair Get(int64_t, at::Generator&) const override { return {}; }
    std::string Describe() const override { return "empty"; }
  };
  auto e = o;
  e.output_dir = Dir("empty");
  EXPECT_THROW(Trainer(e, std::make_shared<Empty>()), Error);
  EXPECT_FALSE(fs::exists(Dir("empty")));
}

TEST_F(TrainerTest, ValidationMetricsAndExtension) {
  auto o = TinyOptions(Dir("run"));
  o.steps = 2;
  o.validate_every = 1;
  o.validation_pairs = 2;
  int calls = 0;
  ValidationExtension ext;
  ext.metric_names = {"hom_acc"};
  ext.evaluate = [&calls](const std::vector<ValidationPair>& pairs) {
    ++calls;
    EXPECT_EQ(pairs.size(), 2u);
    for (const auto& p : pairs) {
      EXPECT_EQ(p.points0.size(0), p.points1.size(0));
      EXPECT_EQ(p.correct.size(0), p.points0.size(0));
      EXPECT_TRUE(p.geometry.has_homography());
    }
    return std::map<std::string, double>{{"hom_acc", 0.5}};
  };
  Trainer t(o, TinyPairs(), TinyPairs(3, false), ext);
  const TrainResult r = t.Run();
  EXPECT_EQ(calls, 2);
  ASSERT_TRUE(r.last_validation.has_value());
  const auto& v = *r.last_validation;
  EXPECT_EQ(v.pairs, 2);
  EXPECT_GE(v.precision, 0);
  EXPECT_LE(v.precision, 1);
  EXPECT_GE(v.switch_accuracy, 0);
  EXPECT_LE(v.switch_accuracy, 1);
  EXPECT_TRUE(std::isfinite(v.loss));
  EXPECT_DOUBLE_EQ(v.extra.at("hom_acc"), 0.5);
  const CsvTable log = ReadCsv(Dir("run/log.csv"));
  ASSERT_GE(log.Column("val_hom_acc"), 0);
  EXPECT_EQ(log.rows[1][log.Column("val_hom_acc")], "0.5");
  EXPECT_FALSE(log.rows[1][log.Column("val_precision")].empty());
  // Validation does not disturb training: the same losses as without it.
  auto p = TinyOptions(Dir("plain"));
  p.steps = 2;
  Trainer plain(p, TinyPairs());
  const auto rp = plain.Run();
  EXPECT_EQ(rp.steps[1].loss, r.steps[1].loss);
}

}  // namespace
}  // namespace rcm
