// Importing pretrained bases (extractor_base.h): the folded MagicPoint against
// a direct evaluation of its original layers (conv → ReLU → BatchNorm, written
// out here), SuperPoint's layout, and bad files.
#include "rcm/model/extractor_base.h"

#include <gtest/gtest.h>

#include "rcm/io/safetensors.h"
#include "rcm/model/rcm_model.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace F = torch::nn::functional;
using TensorMap = std::map<std::string, torch::Tensor>;

// A MagicPoint-layout file's tensors with random convolutions and BatchNorms
// (scales in [0.5, 1.5], shifts and means of size ~0.3, as a trained one has).
TensorMap RandomMagicPoint(uint64_t seed) {
  torch::manual_seed(seed);
  TensorMap t;
  auto add_conv = [&t](const std::string& p, int64_t out, int64_t in, int64_t k) {
    t[p + ".weight"] = torch::randn({out, in, k, k}) * std::sqrt(2.0 / (in * k * k));
    t[p + ".bias"] = torch::randn({out}) * 0.1;
  };
  auto add_bn = [&t](const std::string& p, int64_t c) {
    t[p + ".weight"] = torch::rand({c}) + 0.5;
    t[p + ".bias"] = torch::randn({c}) * 0.3;
    t[p + ".running_mean"] = torch::rand({c}) * 0.5;
    t[p + ".running_var"] = torch::rand({c}) + 0.2;
  };
  const std::vector<std::tuple<std::string, int64_t, int64_t>> blocks = {
      {"block1_1", 64, 1},    {"block1_2", 64, 64},   {"block2_1", 64, 64},
      {"block2_2", 64, 64},   {"block3_1", 128, 64},  {"block3_2", 128, 128},
      {"block4_1", 128, 128}, {"block4_2", 128, 128}};
  for (const auto& [name, out, in] : blocks) {
    add_conv("backbone." + name + ".0", out, in, 3);
    add_bn("backbone." + name + ".2", out);
  }
  add_conv("detector_head.convPa", 256, 128, 3);
  add_bn("detector_head.bnPa", 256);
  add_conv("detector_head.convPb", 65, 256, 1);
  add_bn("detector_head.bnPb", 65);
  return t;
}

// The original MagicPoint forward pass to the detector logits, layer by layer
// as its README gives it: conv → ReLU → BatchNorm (eval, eps 1e-5), max pools
// after block1_2, block2_2, block3_2; convPb → BatchNorm without ReLU.
torch::Tensor OriginalLogits(const TensorMap& t, const torch::Tensor& image) {
  auto bn = [&t](const torch::Tensor& x, const std::string& p) {
    return F::batch_norm(x, t.at(p + ".running_mean"), t.at(p + ".running_var"),
                         F::BatchNormFuncOptions()
                             .weight(t.at(p + ".weight"))
                             .bias(t.at(p + ".bias"))
                             .training(false)
                             .eps(1e-5));
  };
  auto conv = [&t](const torch::Tensor& x, const std::string& p, int64_t pad) {
    return F::conv2d(x, t.at(p + ".weight"),
                     F::Conv2dFuncOptions().bias(t.at(p + ".bias")).padding(pad));
  };
  auto block = [&](const torch::Tensor& x, const std::string& name) {
    const std::string p = "backbone." + name;
    return bn(torch::relu(conv(x, p + ".0", 1)), p + ".2");
  };
  auto pool = [](const torch::Tensor& x) { return F::max_pool2d(x, F::MaxPool2dFuncOptions(2)); };
  auto x = block(block(image, "block1_1"), "block1_2");
  x = block(block(pool(x), "block2_1"), "block2_2");
  x = block(block(pool(x), "block3_1"), "block3_2");
  x = block(block(pool(x), "block4_1"), "block4_2");
  x = bn(torch::relu(conv(x, "detector_head.convPa", 1)), "detector_head.bnPa");
  return bn(conv(x, "detector_head.convPb", 0), "detector_head.bnPb");
}

// The folded base loaded into an RCM-Lite model, its detector logits.
torch::Tensor FoldedLogits(const ExtractorBase& base, const torch::Tensor& image) {
  RcmModel model{ModelConfig(Variant::kRcmLite)};
  LoadExtractorBase(base, *model);
  model->eval();
  torch::NoGradGuard no_grad;
  return model->extractor->Forward(image, 4).logits;
}

struct LogitDifference {
  double interior = 0, border = 0;  // max |folded − original|
  double scale = 0;                 // max |original|
};

// Cells within `margin` of the border are "border".
LogitDifference Compare(const torch::Tensor& folded, const torch::Tensor& original,
                        int64_t margin) {
  const auto diff = (folded - original).abs();
  const int64_t h = diff.size(2), w = diff.size(3);
  LogitDifference d;
  d.interior = diff.slice(2, margin, h - margin).slice(3, margin, w - margin).max().item<double>();
  d.border = diff.max().item<double>();
  d.scale = original.abs().max().item<double>();
  return d;
}

std::string WriteTemp(const std::string& name, const TensorMap& t) {
  const auto path = (testing::TempDir("extractor_base") / name).string();
  WriteSafetensors(path, t);
  return path;
}

// Folding errors reach this many cells into the image (zero padding of the
// BatchNorm outputs, spread by the 3×3 convolutions at each level).
constexpr int64_t kBorderCells = 5;

TEST(ExtractorBase, FoldedMagicPointEqualsOriginalInTheInterior) {
  const TensorMap t = RandomMagicPoint(1);
  const ExtractorBase base = ReadExtractorBase(WriteTemp("magicpoint.safetensors", t));
  EXPECT_EQ(base.layout, BaseLayout::kMagicPoint);
  EXPECT_FALSE(base.has_descriptor_head());
  EXPECT_EQ(base.modules, kBaseEncoderDetectorModules);
  EXPECT_EQ(base.tensors.size(), 20u);
  torch::manual_seed(2);
  const auto image = F::avg_pool2d(torch::rand({1, 1, 192, 256}),
                                   F::AvgPool2dFuncOptions(3).stride(1).padding(1));
  const auto d = Compare(FoldedLogits(base, image), OriginalLogits(t, image), kBorderCells);
  EXPECT_LT(d.interior, 1e-4 * std::max(1.0, d.scale)) << "logit scale " << d.scale;
  // The border does differ (the original pads the BatchNorm output with 0).
  EXPECT_GT(d.border, 1e-3);
  std::cout << "random MagicPoint: max |logit difference| interior " << d.interior << ", border "
            << d.border << " (logits up to " << d.scale << ")" << std::endl;
}

TEST(ExtractorBase, SharedMagicPointFoldsExactlyInTheInterior) {
  RCM_REQUIRE_SHARED_DIR();
  const auto path = testing::SharedDir() / "pretrained" / "magicpoint_coco_s2.safetensors";
  const auto fixture = testing::SharedDir() / "parity" / "rcm_indoor_320x240.safetensors";
  const TensorMap t = ReadSafetensors(path.string()).tensors;
  const ExtractorBase base = ReadExtractorBase(path.string());
  // A real image (the indoor parity pair's first image, 320×240).
  const auto image = ReadSafetensors(fixture.string()).tensors.at("in.image0");
  const auto original = OriginalLogits(t, image);
  const auto d = Compare(FoldedLogits(base, image), original, kBorderCells);
  EXPECT_LT(d.interior, 1e-4);
  std::cout << "magicpoint_coco_s2 on a 320x240 photo: max |logit difference| interior "
            << d.interior << ", within " << kBorderCells << " cells of the border " << d.border
            << " (logits up to " << d.scale << ")" << std::endl;
  // Scores the detector gives: the interior argmax is the same everywhere.
  const auto folded = FoldedLogits(base, image);
  const auto inner = [](const torch::Tensor& x) {
    return x.slice(2, kBorderCells, x.size(2) - kBorderCells)
        .slice(3, kBorderCells, x.size(3) - kBorderCells)
        .argmax(1);
  };
  EXPECT_TRUE(torch::equal(inner(folded), inner(original)));
  // The difference ring by ring (ring k: cells k from the nearest border).
  const auto diff = (folded - original).abs().amax(1)[0];
  const int64_t h = diff.size(0), w = diff.size(1);
  const auto rows = torch::arange(h).view({-1, 1}), cols = torch::arange(w).view({1, -1});
  const auto ring = torch::minimum(torch::minimum(rows, h - 1 - rows),
                                   torch::minimum(cols, w - 1 - cols));
  std::cout << "max |logit difference| by distance from the border (cells):";
  for (int64_t k = 0; k <= kBorderCells; ++k) {
    const auto in_ring = k < kBorderCells ? ring == k : ring >= k;
    std::cout << " " << k << (k < kBorderCells ? ": " : "+: ")
              << diff.masked_select(in_ring).max().item<double>();
  }
  std::cout << std::endl;
}

TEST(ExtractorBase, SuperPointLayoutIsRenamedWithItsDescriptorHead) {
  RcmModel reference{ModelConfig(Variant::kRcm)};
  TensorMap t;
  for (const auto& kv : reference->named_parameters()) {
    const std::string& k = kv.key();
    const std::string prefix = "extractor.";
    if (k.rfind(prefix, 0) != 0) continue;
    const std::string rest = k.substr(prefix.size());
    const std::string module = rest.substr(0, rest.find('.'));
    bool base = false;
    for (const auto& m : kBaseEncoderDetectorModules) base |= m == module;
    for (const auto& m : kBaseDescriptorModules) base |= m == module;
    if (base) t[rest] = kv.value().detach().clone();
  }
  ASSERT_EQ(t.size(), 24u);  // Magic Leap's superpoint_v1: 12 convolutions
  const ExtractorBase base = ReadExtractorBase(WriteTemp("superpoint.safetensors", t));
  EXPECT_EQ(base.layout, BaseLayout::kSuperPoint);
  EXPECT_TRUE(base.has_descriptor_head());
  RcmModel model{ModelConfig(Variant::kRcm)};
  LoadExtractorBase(base, *model);
  const auto params = model->named_parameters();
  for (const auto& kv : t) {
    EXPECT_TRUE(torch::equal(params["extractor." + kv.first], kv.second)) << kv.first;
  }
  // An RCM file (what `rcm import-base` writes) reads back as the same base.
  const ExtractorBase again = ReadExtractorBase(WriteTemp("rcm_base.safetensors", base.tensors));
  EXPECT_EQ(again.layout, BaseLayout::kRcm);
  EXPECT_EQ(again.modules, base.modules);
  for (const auto& kv : base.tensors) EXPECT_TRUE(torch::equal(again.tensors.at(kv.first), kv.second));
}

TEST(ExtractorBase, BadFilesNameTheTensor) {
  using testing::ExpectError;
  auto read = [](const TensorMap& t) { return ReadExtractorBase(WriteTemp("bad.safetensors", t)); };
  {
    TensorMap t = RandomMagicPoint(3);
    t.erase("backbone.block3_1.2.running_var");
    ExpectError([&] { read(t); }, "tensor 'backbone.block3_1.2.running_var' is missing");
  }
  {
    TensorMap t = RandomMagicPoint(3);
    t["detector_head.convPa.weight"] = torch::zeros({256, 128, 1, 1});
    ExpectError([&] { read(t); },
                "'detector_head.convPa.weight' has shape [256, 128, 1, 1], expected [256, 128, 3, 3]");
  }
  {
    TensorMap t = RandomMagicPoint(3);
    t["backbone.block2_2.2.weight"][7] = -0.5;
    ExpectError([&] { read(t); }, "BatchNorm 'backbone.block2_2.2' has scale -");
    t["backbone.block2_2.2.weight"][7] = 0.0;
    ExpectError([&] { read(t); }, "at channel 7 (tensor 'backbone.block2_2.2.weight')");
  }
  {
    TensorMap t = RandomMagicPoint(3);
    t["backbone.block1_1.2.running_var"][0] = -1.0;
    ExpectError([&] { read(t); }, "'backbone.block1_1.2.running_var' has negative values");
  }
  {
    TensorMap t = RandomMagicPoint(3);
    t["backbone.block1_1.0.bias"][3] = std::numeric_limits<float>::quiet_NaN();
    ExpectError([&] { read(t); }, "'backbone.block1_1.0.bias' has non-finite values");
  }
  {
    TensorMap t = RandomMagicPoint(3);
    t["descriptor_head.convDa.weight"] = torch::zeros({256, 128, 3, 3});
    ExpectError([&] { read(t); }, "unexpected tensor 'descriptor_head.convDa.weight'");
  }
  {
    TensorMap t = {{"conv1a.weight", torch::zeros({64, 1, 3, 3})},
                   {"conv1a.bias", torch::zeros({64})}};
    ExpectError([&] { read(t); }, "tensor 'conv1b.weight' is missing");
  }
  ExpectError([&] { read({{"weight", torch::zeros({3})}}); }, "is not an extractor base");
  const auto missing = testing::TempDir("extractor_base_missing") / "base.safetensors";
  ExpectError([&] { ReadExtractorBase(missing.string()); }, "does not exist");
}

TEST(ExtractorBase, LoadRefusesAModelWithOtherShapesAndCopiesNothing) {
  ExtractorBase base;
  base.source = "test";
  base.tensors["extractor.conv1a.weight"] = torch::ones({64, 1, 3, 3});
  base.tensors["extractor.conv1b.weight"] = torch::ones({32, 64, 3, 3});
  RcmModel model{ModelConfig(Variant::kRcm)};
  const auto before = model->extractor->conv1a->weight.clone();
  testing::ExpectError([&] { LoadExtractorBase(base, *model); },
                       "'extractor.conv1b.weight' has shape [32, 64, 3, 3], the model's is [64, 64, 3, 3]");
  EXPECT_TRUE(torch::equal(model->extractor->conv1a->weight, before));
  base.tensors.erase("extractor.conv1b.weight");
  base.tensors["extractor.convX.weight"] = torch::ones({1});
  testing::ExpectError([&] { LoadExtractorBase(base, *model); },
                       "'extractor.convX.weight' has no counterpart in the model");
}

}  // namespace
}  // namespace rcm
