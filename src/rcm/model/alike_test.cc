// ALIKE (alike.h): parity with the authors' outputs on the fixtures of
// ../shared/pretrained (scores map everywhere, descriptors at 400 pixels and
// the map pooled by 8), strict loading, and the keypoint detector DKD.
#include "rcm/model/alike.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>

#include "rcm/io/safetensors.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace F = torch::nn::functional;
using Tensors = std::map<std::string, torch::Tensor>;
using testing::ErrorOf;
using testing::ExpectError;

std::string Pretrained(const std::string& name) {
  return (testing::SharedDir() / "pretrained" / (name + ".safetensors")).string();
}

double MaxAbs(const torch::Tensor& a, const torch::Tensor& b) {
  return (a.to(torch::kDouble) - b.to(torch::kDouble)).abs().max().item<double>();
}

bool Has(const std::string& key, const char* part) { return key.find(part) != std::string::npos; }

// A model's tensors as a file holds them (no counters): random values of a
// trained network's sizes (He-scaled convolutions, BatchNorms near identity).
Tensors RandomTensors(AlikeVariant variant) {
  torch::manual_seed(0);
  Alike model{AlikeConfig(variant)};
  Tensors t;
  for (auto& [key, value] : StateDict(*model)) {
    if (Has(key, "num_batches_tracked")) continue;
    if (value.dim() == 4) {
      t[key] = torch::randn_like(value) * std::sqrt(2.0 / (value[0].numel()));
    } else if (Has(key, "running_var") || (Has(key, ".bn") && Has(key, ".weight"))) {
      t[key] = torch::rand_like(value) + 0.5;
    } else {
      t[key] = torch::randn_like(value) * 0.1;
    }
  }
  return t;
}

// A copy whose tensors share no memory with the original's.
Tensors Clone(const Tensors& t) {
  Tensors out;
  for (const auto& [key, value] : t) out[key] = value.clone();
  return out;
}

class AlikeParityTest : public ::testing::TestWithParam<const char*> {};

TEST_P(AlikeParityTest, MatchesTheAuthorsOutputs) {
  RCM_REQUIRE_SHARED_DIR();
  const std::string variant = GetParam();
  Alike model = LoadAlike(Pretrained(variant), torch::kCPU, ParseAlikeVariant(variant));
  EXPECT_EQ(model->config.variant, ParseAlikeVariant(variant));
  const Tensors fixture = ReadSafetensors(Pretrained(variant + "_fixture")).tensors;
  torch::InferenceMode guard;
  for (const std::string image : {"a", "b"}) {
    SCOPED_TRACE(variant + " " + image);
    const AlikeOutput out = model->Forward(fixture.at(image + ".image"));
    const auto& scores = fixture.at(image + ".scores_map");
    ASSERT_EQ(out.scores_map.sizes(), scores.sizes());
    ASSERT_EQ(out.descriptor_map.size(1), 128);
    const double e_scores = MaxAbs(out.scores_map, scores);

    const auto desc = SampleAlikeDescriptors(out.descriptor_map[0], fixture.at(image + ".at"));
    const double e_at = MaxAbs(desc, fixture.at(image + ".desc_at"));

    const auto pooled = F::normalize(F::avg_pool2d(out.descriptor_map, F::AvgPool2dFuncOptions(8)),
                                     F::NormalizeFuncOptions().p(2).dim(1));
    const auto& pool8 = fixture.at(image + ".desc_pool8");
    ASSERT_EQ(pooled.sizes(), pool8.sizes());
    const double e_pool = MaxAbs(pooled, pool8);
    std::printf("%s %s: max |error| scores_map %.3g, desc_at %.3g, desc_pool8 %.3g\n",
                variant.c_str(), image.c_str(), e_scores, e_at, e_pool);
    EXPECT_LT(e_scores, 1e-4);
    EXPECT_LT(e_at, 1e-4);
    EXPECT_LT(e_pool, 1e-4);
    const auto norms = out.descriptor_map.norm(2, 1);
    EXPECT_LT((norms - 1).abs().max().item<double>(), 1e-5);
  }
}

INSTANTIATE_TEST_SUITE_P(Variants, AlikeParityTest, ::testing::Values("alike-n", "alike-l"));

// A batch gives each image's own result, with autograd off (NoGradGuard, as a
// teacher runs) as with InferenceMode, and gradients flow when it is on.
TEST(AlikeTest, BatchesAndAutogradModes) {
  Alike model = BuildAlike(RandomTensors(AlikeVariant::kAlikeN), "random");
  torch::manual_seed(1);
  const auto images = torch::rand({2, 3, 40, 70});
  AlikeOutput batch;
  {
    torch::NoGradGuard no_grad;
    batch = model->Forward(images);
  }
  EXPECT_EQ(batch.descriptor_map.sizes(), (std::vector<int64_t>{2, 128, 40, 70}));
  EXPECT_EQ(batch.scores_map.sizes(), (std::vector<int64_t>{2, 1, 40, 70}));
  for (int64_t i = 0; i < 2; ++i) {
    torch::InferenceMode guard;
    const AlikeOutput one = model->Forward(images.narrow(0, i, 1));
    EXPECT_LT(MaxAbs(one.descriptor_map, batch.descriptor_map.narrow(0, i, 1)), 1e-5);
    EXPECT_LT(MaxAbs(one.scores_map, batch.scores_map.narrow(0, i, 1)), 1e-5);
  }
  const auto x = images.clone().requires_grad_(true);
  model->Forward(x).scores_map.sum().backward();
  ASSERT_TRUE(x.grad().defined());
  EXPECT_GT(x.grad().abs().sum().item<double>(), 0.0);
}

TEST(AlikeTest, ChannelsLastGivesTheSameMaps) {
  Alike model = BuildAlike(RandomTensors(AlikeVariant::kAlikeL), "random");
  torch::InferenceMode guard;
  const auto image = torch::rand({1, 3, 50, 70});
  const AlikeOutput a = model->Forward(image);
  model->UseChannelsLast();
  EXPECT_TRUE(model->channels_last());
  const AlikeOutput b = model->Forward(image);
  EXPECT_LT(MaxAbs(a.descriptor_map, b.descriptor_map), 1e-5);
  EXPECT_LT(MaxAbs(a.scores_map, b.scores_map), 1e-5);
  EXPECT_EQ(b.descriptor_map.sizes(), a.descriptor_map.sizes());
}

// train() does not change the BatchNorms: they always use the running statistics.
TEST(AlikeTest, TrainModeKeepsRunningStatistics) {
  Alike model = BuildAlike(RandomTensors(AlikeVariant::kAlikeL), "random");
  torch::NoGradGuard no_grad;
  const auto image = torch::rand({1, 3, 32, 32});
  const auto before = model->Forward(image).scores_map;
  const auto mean = model->block1->bn1->running_mean.clone();
  model->train();
  const auto after = model->Forward(image).scores_map;
  EXPECT_TRUE(torch::equal(before, after));
  EXPECT_TRUE(torch::equal(mean, model->block1->bn1->running_mean));
}

TEST(AlikeTest, RegisteredNamesAreTheCheckpointKeys) {
  const Tensors n = RandomTensors(AlikeVariant::kAlikeN), l = RandomTensors(AlikeVariant::kAlikeL);
  EXPECT_EQ(n.size(), 51u);
  EXPECT_EQ(l.size(), 52u);
  EXPECT_EQ(l.count("convhead1.weight"), 1u);
  EXPECT_EQ(n.count("convhead1.weight"), 0u);
  EXPECT_EQ(l.at("block4.downsample.weight").sizes(), (std::vector<int64_t>{128, 128, 1, 1}));
  EXPECT_EQ(n.at("block2.downsample.bias").sizes(), (std::vector<int64_t>{32}));
  EXPECT_EQ(n.at("convhead2.weight").sizes(), (std::vector<int64_t>{129, 128, 1, 1}));
}

TEST(AlikeTest, TheRealFilesHaveTheModelsKeys) {
  RCM_REQUIRE_SHARED_DIR();
  for (AlikeVariant v : {AlikeVariant::kAlikeN, AlikeVariant::kAlikeL}) {
    const Tensors file = ReadSafetensors(Pretrained(AlikeVariantName(v))).tensors;
    const Tensors model = RandomTensors(v);
    ASSERT_EQ(file.size(), model.size());
    for (const auto& [key, value] : model) {
      ASSERT_EQ(file.count(key), 1u) << key;
      EXPECT_EQ(file.at(key).sizes(), value.sizes()) << key;
    }
  }
}

TEST(AlikeTest, LoadingIsStrict) {
  const Tensors good = RandomTensors(AlikeVariant::kAlikeL);
  EXPECT_NO_THROW(BuildAlike(good, "good"));
  {
    Tensors t = Clone(good);  // with the counters, as the authors' .pth has them
    t["block1.bn1.num_batches_tracked"] = torch::tensor(int64_t{7});
    EXPECT_NO_THROW(BuildAlike(t, "counters"));
  }
  {
    Tensors t = Clone(good);
    t.erase("block2.bn1.running_var");
    ExpectError([&] { BuildAlike(t, "missing.safetensors"); }, "block2.bn1.running_var");
    ExpectError([&] { BuildAlike(t, "missing.safetensors"); }, "missing.safetensors");
  }
  {
    Tensors t = Clone(good);
    t["conv4.weight"] = torch::zeros({32, 64, 1, 1});
    const std::string e = ErrorOf([&] { BuildAlike(t, "shape"); });
    EXPECT_NE(e.find("conv4.weight"), std::string::npos) << e;
    EXPECT_NE(e.find("[32, 64, 1, 1]"), std::string::npos) << e;
    EXPECT_NE(e.find("[32, 128, 1, 1]"), std::string::npos) << e;
  }
  {
    Tensors t = Clone(good);
    t["block3.bn2.weight"][5] = std::nanf("");
    ExpectError([&] { BuildAlike(t, "nan"); }, "block3.bn2.weight");
    t = Clone(good);
    t["convhead2.weight"][0][0][0][0] = INFINITY;
    ExpectError([&] { BuildAlike(t, "inf"); }, "convhead2.weight");
  }
  {
    Tensors t = Clone(good);
    t["block5.conv1.weight"] = torch::zeros({1});
    ExpectError([&] { BuildAlike(t, "extra"); }, "block5.conv1.weight");
  }
  {
    Tensors t = Clone(good);  // alike-l without convhead1 is still alike-l, lacking it
    t.erase("convhead1.weight");
    ExpectError([&] { BuildAlike(t, "no_head1"); }, "convhead1.weight");
  }
  ExpectError([&] { BuildAlike(good, "large", AlikeVariant::kAlikeN); }, "are alike-l");
  ExpectError([&] { BuildAlike(RandomTensors(AlikeVariant::kAlikeN), "n", AlikeVariant::kAlikeL); },
              "not alike-l");
  ExpectError([&] { BuildAlike({}, "empty"); }, "no tensors in empty");
  ExpectError(
      [&] {
        BuildAlike({{"block1.conv1.weight", torch::zeros({8, 3, 3, 3})}}, "tiny");
      },
      "[8, 3, 3, 3]");
}

TEST(AlikeTest, WrongFilesNameTheTensor) {
  const auto dir = testing::TempDir("alike_wrong_files");
  ExpectError([&] { LoadAlike((dir / "absent.safetensors").string()); }, "absent.safetensors");
  const auto other = (dir / "other.safetensors").string();
  WriteSafetensors(other, {{"extractor.conv1a.weight", torch::zeros({64, 1, 3, 3})}});
  const std::string e = ErrorOf([&] { LoadAlike(other); });
  EXPECT_NE(e.find("block1.conv1.weight"), std::string::npos) << e;
  EXPECT_NE(e.find("other.safetensors"), std::string::npos) << e;
  if (!testing::SharedDir().empty()) {  // the fixture is no weights file
    ExpectError([&] { LoadAlike(Pretrained("alike-l_fixture")); }, "block1.conv1.weight");
  }
  std::filesystem::remove_all(dir);
}

TEST(AlikeTest, ForwardChecksItsInput) {
  Alike model = BuildAlike(RandomTensors(AlikeVariant::kAlikeN), "random");
  torch::NoGradGuard no_grad;
  ExpectError([&] { model->Forward(torch::zeros({1, 1, 32, 32})); }, "[B, 3, H, W]");
  ExpectError([&] { model->Forward(torch::zeros({3, 32, 32})); }, "[B, 3, H, W]");
  ExpectError(
      [&] {
        model->Forward(torch::zeros({1, 3, 32, 32}, torch::kUInt8));
      },
      "floating-point");
  // Sizes that are no multiple of 32, down to one pixel, are padded and cropped.
  EXPECT_EQ(model->Forward(torch::rand({1, 3, 1, 1})).scores_map.sizes(),
            (std::vector<int64_t>{1, 1, 1, 1}));
  EXPECT_EQ(model->Forward(torch::rand({1, 3, 33, 65})).descriptor_map.sizes(),
            (std::vector<int64_t>{1, 128, 33, 65}));
}

TEST(AlikeTest, VariantNames) {
  for (AlikeVariant v : {AlikeVariant::kAlikeN, AlikeVariant::kAlikeL}) {
    EXPECT_EQ(ParseAlikeVariant(AlikeVariantName(v)), v);
  }
  ExpectError([] { ParseAlikeVariant("alike-t"); }, "alike-t");
}

// A map with Gaussian bumps at known places, and a random descriptor map.
AlikeOutput SyntheticOutput(const std::vector<std::array<double, 3>>& bumps, int64_t h, int64_t w) {
  const auto ys = torch::arange(h, torch::kDouble).view({h, 1});
  const auto xs = torch::arange(w, torch::kDouble).view({1, w});
  auto s = torch::zeros({h, w}, torch::kDouble);
  for (const auto& [x, y, peak] : bumps) {
    s = torch::maximum(s, peak * torch::exp(-((xs - x).pow(2) + (ys - y).pow(2)) / 2.0));
  }
  AlikeOutput out;
  out.scores_map = s.to(torch::kFloat).view({1, 1, h, w});
  torch::manual_seed(3);
  out.descriptor_map = F::normalize(torch::randn({1, 16, h, w}), F::NormalizeFuncOptions().dim(1));
  return out;
}

TEST(AlikeKeypointsTest, FindsRefinesAndOrdersMaxima) {
  // A symmetric bump at an integer pixel stays there; one between pixels
  // moves towards its true centre; a bump below the threshold and one in the
  // border are dropped.
  const AlikeOutput out =
      SyntheticOutput({{20, 12, 0.9}, {40.4, 25.0, 0.8}, {10, 30, 0.15}, {1, 20, 0.95}}, 40, 60);
  const auto k = DetectAlikeKeypoints(out);
  ASSERT_EQ(k.size(), 1u);
  ASSERT_EQ(k[0].keypoints.size(0), 2);
  const auto xy = k[0].keypoints;
  EXPECT_NEAR(xy[0][0].item<float>(), 20.f, 1e-5);
  EXPECT_NEAR(xy[0][1].item<float>(), 12.f, 1e-5);
  EXPECT_GT(xy[1][0].item<float>(), 40.05f);
  EXPECT_LT(xy[1][0].item<float>(), 40.4f);
  EXPECT_NEAR(xy[1][1].item<float>(), 25.f, 1e-5);
  EXPECT_GT(k[0].scores[0].item<float>(), k[0].scores[1].item<float>());
  // Descriptors: the map sampled at the refined positions, unit length.
  EXPECT_LT(MaxAbs(k[0].descriptors, SampleAlikeDescriptors(out.descriptor_map[0], xy)), 1e-6);
  EXPECT_LT((k[0].descriptors.norm(2, 1) - 1).abs().max().item<double>(), 1e-5);
  EXPECT_LT(MaxAbs(k[0].descriptors[0], out.descriptor_map[0].select(1, 12).select(1, 20)), 1e-5);

  AlikeKeypointOptions options;
  options.max_keypoints = 1;
  EXPECT_EQ(DetectAlikeKeypoints(out, options)[0].keypoints.size(0), 1);
  options = {};
  options.border = 0;  // the border bump comes back
  EXPECT_EQ(DetectAlikeKeypoints(out, options)[0].keypoints.size(0), 3);
  options = {};
  options.threshold = 0.1f;  // the faint one too
  EXPECT_EQ(DetectAlikeKeypoints(out, options)[0].keypoints.size(0), 3);
}

TEST(AlikeKeypointsTest, NothingAboveTheThresholdIsEmpty) {
  const AlikeOutput out = SyntheticOutput({{20, 12, 0.1}}, 32, 32);
  const auto k = DetectAlikeKeypoints(out);
  ASSERT_EQ(k.size(), 1u);
  EXPECT_EQ(k[0].keypoints.sizes(), (std::vector<int64_t>{0, 2}));
  EXPECT_EQ(k[0].scores.sizes(), (std::vector<int64_t>{0}));
  EXPECT_EQ(k[0].descriptors.sizes(), (std::vector<int64_t>{0, 16}));
}

TEST(AlikeKeypointsTest, OnTheRealMap) {
  RCM_REQUIRE_SHARED_DIR();
  Alike model = LoadAlike(Pretrained("alike-l"));
  const Tensors fixture = ReadSafetensors(Pretrained("alike-l_fixture")).tensors;
  torch::InferenceMode guard;
  const AlikeOutput out = model->Forward(fixture.at("b.image"));
  const auto k = DetectAlikeKeypoints(out)[0];
  const int64_t n = k.keypoints.size(0);
  std::printf("alike-l on b (256x192): %ld keypoints\n", static_cast<long>(n));
  ASSERT_GT(n, 20);
  EXPECT_TRUE((k.scores > 0.2).all().item<bool>());
  EXPECT_TRUE((k.scores.slice(0, 1) <= k.scores.slice(0, 0, n - 1)).all().item<bool>());
  const auto x = k.keypoints.select(1, 0), y = k.keypoints.select(1, 1);
  EXPECT_TRUE((x >= 1).all().item<bool>() && (x <= 256 - 2).all().item<bool>());
  EXPECT_TRUE((y >= 1).all().item<bool>() && (y <= 192 - 2).all().item<bool>());
  EXPECT_EQ(k.descriptors.size(1), 128);
  EXPECT_LT((k.descriptors.norm(2, 1) - 1).abs().max().item<double>(), 1e-5);
}

TEST(AlikeKeypointsTest, OptionsCheck) {
  EXPECT_NO_THROW(AlikeKeypointOptions().Check());
  EXPECT_EQ(AlikeKeypointOptions().effective_border(), 3);
  auto bad = [](auto edit, const char* field) {
    AlikeKeypointOptions o;
    edit(o);
    ExpectError([&] { o.Check(); }, field);
  };
  bad([](auto& o) { o.radius = 0; }, "radius");
  bad([](auto& o) { o.threshold = 1.f; }, "threshold");
  bad([](auto& o) { o.threshold = -0.1f; }, "threshold");
  bad([](auto& o) { o.max_keypoints = 0; }, "max_keypoints");
  bad([](auto& o) { o.temperature = 0.f; }, "temperature");
}

}  // namespace
}  // namespace rcm
