#include "rcm/model/extractor_base.h"

#include <set>

#include "rcm/io/safetensors.h"
#include "rcm/model/rcm_model.h"
#include "rcm/util/check.h"

namespace rcm {

const std::vector<std::string> kBaseEncoderDetectorModules = {
    "conv1a", "conv1b", "conv2a", "conv2b", "conv3a", "conv3b",
    "conv4a", "conv4b", "convPa", "convPb"};
const std::vector<std::string> kBaseDescriptorModules = {"convDa", "convDb"};

namespace {

// Weight shapes of the base modules (spec §1); biases are [out].
const std::map<std::string, std::vector<int64_t>>& BaseWeightShapes() {
  static const std::map<std::string, std::vector<int64_t>> shapes = {
      {"conv1a", {64, 1, 3, 3}},    {"conv1b", {64, 64, 3, 3}},   {"conv2a", {64, 64, 3, 3}},
      {"conv2b", {64, 64, 3, 3}},   {"conv3a", {128, 64, 3, 3}},  {"conv3b", {128, 128, 3, 3}},
      {"conv4a", {128, 128, 3, 3}}, {"conv4b", {128, 128, 3, 3}}, {"convPa", {256, 128, 3, 3}},
      {"convPb", {65, 256, 1, 1}},  {"convDa", {256, 128, 3, 3}}, {"convDb", {256, 256, 1, 1}}};
  return shapes;
}

std::string ShapeString(at::IntArrayRef s) {
  std::string out = "[";
  for (size_t i = 0; i < s.size(); ++i) out += (i ? ", " : "") + std::to_string(s[i]);
  return out + "]";
}

// The tensor `key` of `t`, float32, with `shape`; rcm::Error naming it otherwise.
torch::Tensor Take(const std::map<std::string, torch::Tensor>& t, const std::string& key,
                   const std::vector<int64_t>& shape, const std::string& source) {
  const auto it = t.find(key);
  RCM_CHECK(it != t.end(), source, ": tensor '", key, "' is missing");
  const torch::Tensor& v = it->second;
  RCM_CHECK(v.sizes() == at::IntArrayRef(shape), source, ": tensor '", key, "' has shape ",
            ShapeString(v.sizes()), ", expected ", ShapeString(shape));
  RCM_CHECK(v.is_floating_point(), source, ": tensor '", key, "' is not floating point");
  RCM_CHECK(torch::isfinite(v).all().item<bool>(), source, ": tensor '", key,
            "' has non-finite values");
  return v.to(torch::kFloat64);
}

void CheckNoOthers(const std::map<std::string, torch::Tensor>& t, const std::set<std::string>& used,
                   const std::string& source, const std::string& layout) {
  for (const auto& kv : t) {
    RCM_CHECK(used.count(kv.first) > 0, source, ": unexpected tensor '", kv.first, "' in a ",
              layout, " file");
  }
}

// BatchNorm (eval) as a per-channel affine map s·z + t.
struct Affine {
  torch::Tensor s, t;  // [C] float64
};

Affine ReadBatchNorm(const std::map<std::string, torch::Tensor>& t, const std::string& prefix,
                     int64_t channels, double eps, const std::string& source,
                     std::set<std::string>& used) {
  const std::vector<int64_t> shape = {channels};
  const auto gamma = Take(t, prefix + ".weight", shape, source);
  const auto beta = Take(t, prefix + ".bias", shape, source);
  const auto mean = Take(t, prefix + ".running_mean", shape, source);
  const auto var = Take(t, prefix + ".running_var", shape, source);
  for (const char* k : {".weight", ".bias", ".running_mean", ".running_var"}) used.insert(prefix + k);
  RCM_CHECK((var >= 0).all().item<bool>(), source, ": tensor '", prefix,
            ".running_var' has negative values");
  Affine a;
  a.s = gamma / torch::sqrt(var + eps);
  const auto bad = (a.s <= 0).nonzero();
  RCM_CHECK(bad.size(0) == 0, source, ": BatchNorm '", prefix, "' has scale ",
            bad.size(0) ? a.s[bad[0][0].item<int64_t>()].item<double>() : 0.0, " <= 0 at channel ",
            bad.size(0) ? bad[0][0].item<int64_t>() : -1, " (tensor '", prefix,
            ".weight'); folding it through ReLU and max pools needs every scale > 0");
  a.t = beta - mean * a.s;
  return a;
}

// conv(s·z + t) = conv'(z): weights scaled per input channel, Σ W·t added to the bias.
void FoldIntoInput(torch::Tensor& w, torch::Tensor& b, const Affine& a) {
  b = b + (w * a.t.view({1, -1, 1, 1})).sum({1, 2, 3});
  w = w * a.s.view({1, -1, 1, 1});
}

// s·conv(z) + t = conv'(z): weights and bias scaled per output channel, t added.
void FoldIntoOutput(torch::Tensor& w, torch::Tensor& b, const Affine& a) {
  w = w * a.s.view({-1, 1, 1, 1});
  b = b * a.s + a.t;
}

}  // namespace

std::string BaseLayoutName(BaseLayout layout) {
  switch (layout) {
    case BaseLayout::kMagicPoint: return "magicpoint";
    case BaseLayout::kSuperPoint: return "superpoint";
    case BaseLayout::kRcm: return "rcm";
  }
  return "?";
}

bool ExtractorBase::has_descriptor_head() const {
  for (const auto& m : modules) {
    if (m == kBaseDescriptorModules[0]) return true;
  }
  return false;
}

ExtractorBase FoldMagicPoint(const std::map<std::string, torch::Tensor>& t,
                             const std::string& source, double eps) {
  // MagicPoint's layer names in RCM's order, with the BatchNorm that ends each.
  struct Layer {
    std::string rcm, conv, bn;
  };
  const std::vector<Layer> layers = {
      {"conv1a", "backbone.block1_1.0", "backbone.block1_1.2"},
      {"conv1b", "backbone.block1_2.0", "backbone.block1_2.2"},
      {"conv2a", "backbone.block2_1.0", "backbone.block2_1.2"},
      {"conv2b", "backbone.block2_2.0", "backbone.block2_2.2"},
      {"conv3a", "backbone.block3_1.0", "backbone.block3_1.2"},
      {"conv3b", "backbone.block3_2.0", "backbone.block3_2.2"},
      {"conv4a", "backbone.block4_1.0", "backbone.block4_1.2"},
      {"conv4b", "backbone.block4_2.0", "backbone.block4_2.2"},
      {"convPa", "detector_head.convPa", "detector_head.bnPa"},
      {"convPb", "detector_head.convPb", "detector_head.bnPb"}};
  std::set<std::string> used;
  ExtractorBase base;
  base.layout = BaseLayout::kMagicPoint;
  base.source = source;
  base.modules = kBaseEncoderDetectorModules;
  Affine previous;  // the BatchNorm of the layer before (none before conv1a)
  for (size_t l = 0; l < layers.size(); ++l) {
    const auto& shape = BaseWeightShapes().at(layers[l].rcm);
    torch::Tensor w = Take(t, layers[l].conv + ".weight", shape, source);
    torch::Tensor b = Take(t, layers[l].conv + ".bias", {shape[0]}, source);
    used.insert(layers[l].conv + ".weight");
    used.insert(layers[l].conv + ".bias");
    const Affine bn = ReadBatchNorm(t, layers[l].bn, shape[0], eps, source, used);
    if (l > 0) FoldIntoInput(w, b, previous);
    if (layers[l].rcm == "convPb") FoldIntoOutput(w, b, bn);
    base.tensors["extractor." + layers[l].rcm + ".weight"] = w.to(torch::kFloat32).contiguous();
    base.tensors["extractor." + layers[l].rcm + ".bias"] = b.to(torch::kFloat32).contiguous();
    previous = bn;
  }
  CheckNoOthers(t, used, source, "MagicPoint");
  return base;
}

namespace {

// SuperPoint (Magic Leap: `conv1a.weight`) or RCM (`extractor.conv1a.weight`)
// names: rename the base modules' tensors. `strict`: no other tensors allowed.
ExtractorBase RenameBase(const std::map<std::string, torch::Tensor>& t, const std::string& prefix,
                         BaseLayout layout, bool strict, const std::string& source) {
  ExtractorBase base;
  base.layout = layout;
  base.source = source;
  base.modules = kBaseEncoderDetectorModules;
  const bool da = t.count(prefix + "convDa.weight") > 0, db = t.count(prefix + "convDb.weight") > 0;
  RCM_CHECK(da == db, source, ": tensor '", prefix, da ? "convDb" : "convDa",
            ".weight' is missing (a descriptor head needs both convDa and convDb)");
  if (da) base.modules.insert(base.modules.end(), kBaseDescriptorModules.begin(),
                              kBaseDescriptorModules.end());
  std::set<std::string> used;
  for (const auto& m : base.modules) {
    const auto& shape = BaseWeightShapes().at(m);
    for (const auto& [suffix, s] : {std::pair<std::string, std::vector<int64_t>>{".weight", shape},
                                    {".bias", {shape[0]}}}) {
      const std::string key = prefix + m + suffix;
      base.tensors["extractor." + m + suffix] = Take(t, key, s, source).to(torch::kFloat32);
      used.insert(key);
    }
  }
  if (strict) CheckNoOthers(t, used, source, BaseLayoutName(layout));
  return base;
}

}  // namespace

ExtractorBase ReadExtractorBase(const std::string& path) {
  const SafetensorsFile file = ReadSafetensors(path);
  const auto& t = file.tensors;
  if (t.count("backbone.block1_1.0.weight")) return FoldMagicPoint(t, path);
  if (t.count("conv1a.weight")) return RenameBase(t, "", BaseLayout::kSuperPoint, true, path);
  for (const char* prefix : {"extractor.", "matcher.extractor.", "model/extractor."}) {
    if (t.count(std::string(prefix) + "conv1a.weight")) {
      // Keep the prefix before "extractor." and read the base modules under it.
      return RenameBase(t, prefix, BaseLayout::kRcm, false, path);
    }
  }
  RCM_THROW(path,
            " is not an extractor base: expected MagicPoint tensors "
            "('backbone.block1_1.0.weight', ...), SuperPoint tensors ('conv1a.weight', ...) "
            "or RCM tensors ('extractor.conv1a.weight', ...)");
}

void LoadExtractorBase(const ExtractorBase& base, RcmModelImpl& model) {
  torch::NoGradGuard no_grad;
  std::map<std::string, torch::Tensor> targets;
  for (const auto& kv : model.named_parameters()) targets[kv.key()] = kv.value();
  for (const auto& kv : base.tensors) {
    const auto it = targets.find(kv.first);
    RCM_CHECK(it != targets.end(), base.source, ": base tensor '", kv.first,
              "' has no counterpart in the model");
    RCM_CHECK(it->second.sizes() == kv.second.sizes(), base.source, ": base tensor '", kv.first,
              "' has shape ", ShapeString(kv.second.sizes()), ", the model's is ",
              ShapeString(it->second.sizes()));
  }
  for (const auto& kv : base.tensors) {
    targets.at(kv.first).copy_(kv.second);  // copy_ keeps the parameter's layout (channels-last)
  }
}

}  // namespace rcm
