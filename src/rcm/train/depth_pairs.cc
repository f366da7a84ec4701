#include "rcm/train/depth_pairs.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>

#include "rcm/io/safetensors.h"
#include "rcm/util/check.h"

namespace rcm {

namespace {

constexpr const char* kFormat = "rcm.depth_pack";
const char* const kFields[] = {"image0", "image1", "depth0", "depth1", "K0", "K1", "T_0to1"};

std::string Key(const char* field, size_t i) { return std::string(field) + "." + std::to_string(i); }

std::string Shape(const torch::Tensor& t) {
  if (!t.defined()) return "undefined";
  std::ostringstream os;
  os << t.sizes() << " " << c10::toString(t.scalar_type());
  return os.str();
}

void CheckTensor(const torch::Tensor& t, torch::ScalarType dtype, int64_t dim, const char* field,
                 const std::string& pair) {
  if (!t.defined() || t.scalar_type() != dtype || t.dim() != dim) {
    RCM_THROW("depth pair '", pair, "': ", field, " must be a ", dim, "-d ", c10::toString(dtype),
              " tensor, got ", Shape(t));
  }
}

}  // namespace

void DepthPairRecord::Check() const {
  CheckTensor(image0, torch::kUInt8, 2, "image0", name);
  CheckTensor(image1, torch::kUInt8, 2, "image1", name);
  CheckTensor(depth0, torch::kFloat, 2, "depth0", name);
  CheckTensor(depth1, torch::kFloat, 2, "depth1", name);
  CheckTensor(K0, torch::kDouble, 2, "K0", name);
  CheckTensor(K1, torch::kDouble, 2, "K1", name);
  CheckTensor(T_0to1, torch::kDouble, 2, "T_0to1", name);
  for (int k = 0; k < 2; ++k) {
    const auto& image = k == 0 ? image0 : image1;
    const auto& depth = k == 0 ? depth0 : depth1;
    RCM_CHECK(image.numel() > 0, "depth pair '", name, "': image", k, " is empty");
    if (depth.sizes() != image.sizes()) {
      RCM_THROW("depth pair '", name, "': depth map ", k, " is ", depth.size(1), "x",
                depth.size(0), " (WxH) but image ", k, " is ", image.size(1), "x", image.size(0),
                "; depth maps must have their image's size");
    }
    RCM_CHECK(torch::isfinite(depth).all().item<bool>() && (depth >= 0).all().item<bool>(),
              "depth pair '", name, "': depth map ", k,
              " has negative or non-finite values (0 marks invalid depth)");
  }
  RCM_CHECK(K0.sizes() == torch::IntArrayRef({3, 3}) && K1.sizes() == torch::IntArrayRef({3, 3}),
            "depth pair '", name, "': K0 and K1 must be 3x3, got ", Shape(K0), " and ", Shape(K1));
  RCM_CHECK(T_0to1.sizes() == torch::IntArrayRef({4, 4}), "depth pair '", name,
            "': T_0to1 must be 4x4, got ", Shape(T_0to1));
  RCM_CHECK(torch::isfinite(K0).all().item<bool>() && torch::isfinite(K1).all().item<bool>() &&
                torch::isfinite(T_0to1).all().item<bool>(),
            "depth pair '", name, "': K or T_0to1 has non-finite values");
  RCM_CHECK(K0[0][0].item<double>() > 0 && K0[1][1].item<double>() > 0 &&
                K1[0][0].item<double>() > 0 && K1[1][1].item<double>() > 0,
            "depth pair '", name, "': focal lengths must be positive");
}

DepthPairSet ReadDepthPack(const std::string& path) {
  const SafetensorsFile file = ReadSafetensors(path);
  const auto format = file.metadata.find("format");
  if (format == file.metadata.end() || format->second != kFormat) {
    RCM_THROW(path, " is not an rcm depth pack (metadata 'format' is not '", kFormat,
              "'; write one with `rcm pack --depth-pairs`)");
  }
  const auto version = file.metadata.find("version");
  if (version == file.metadata.end() || version->second != std::to_string(kDepthPackVersion)) {
    RCM_THROW("depth pack ", path, " has version ",
              version == file.metadata.end() ? "(none)" : version->second,
              ", this build reads version ", kDepthPackVersion);
  }
  const auto names_it = file.metadata.find("names");
  RCM_CHECK(names_it != file.metadata.end(), "depth pack ", path, " has no 'names' metadata");
  std::vector<std::string> names;
  try {
    names = nlohmann::json::parse(names_it->second).get<std::vector<std::string>>();
  } catch (const std::exception& e) {
    RCM_THROW("depth pack ", path, ": 'names' is not a JSON list of strings (", e.what(), ")");
  }
  RCM_CHECK(file.tensors.size() == 7 * names.size(), "depth pack ", path, " holds ",
            file.tensors.size(), " tensors, expected 7 per pair for ", names.size(), " pairs");
  DepthPairSet set;
  set.source = path;
  for (size_t i = 0; i < names.size(); ++i) {
    std::map<std::string, torch::Tensor> t;
    for (const char* field : kFields) {
      const auto it = file.tensors.find(Key(field, i));
      if (it == file.tensors.end()) RCM_THROW("depth pack ", path, " has no tensor ", Key(field, i));
      t[field] = it->second;
    }
    DepthPairRecord r{names[i], t["image0"], t["image1"], t["depth0"], t["depth1"],
                      t["K0"],   t["K1"],     t["T_0to1"], {}};
    try {
      r.Check();
    } catch (const Error& e) {
      RCM_THROW("depth pack ", path, ": ", e.what());
    }
    set.pairs.push_back(std::move(r));
  }
  return set;
}

void WriteDepthPack(const std::string& path, const DepthPairSet& set) {
  RCM_CHECK(!set.pairs.empty(), "refusing to write an empty depth pack to ", path);
  std::map<std::string, torch::Tensor> tensors;
  nlohmann::json names = nlohmann::json::array();
  for (size_t i = 0; i < set.pairs.size(); ++i) {
    const DepthPairRecord& r = set.pairs[i];
    r.Check();
    const torch::Tensor values[] = {r.image0, r.image1, r.depth0, r.depth1, r.K0, r.K1, r.T_0to1};
    for (int f = 0; f < 7; ++f) tensors[Key(kFields[f], i)] = values[f];
    names.push_back(r.name);
  }
  WriteSafetensors(path, tensors,
                   {{"format", kFormat},
                    {"version", std::to_string(kDepthPackVersion)},
                    {"names", names.dump()}});
}

torch::Tensor ScaleIntrinsics(const torch::Tensor& K, ImageSize from, ImageSize to) {
  RCM_CHECK(from.height > 0 && from.width > 0 && to.height > 0 && to.width > 0,
            "ScaleIntrinsics: sizes must be positive");
  const double sx = static_cast<double>(to.width) / from.width;
  const double sy = static_cast<double>(to.height) / from.height;
  const auto S = torch::tensor({sx, 0.0, 0.5 * sx - 0.5, 0.0, sy, 0.5 * sy - 0.5, 0.0, 0.0, 1.0},
                               torch::kDouble)
                     .view({3, 3});
  return torch::matmul(S, K.to(torch::kDouble));
}

ImageSize FitSize(ImageSize size, int max_long_side, int multiple) {
  RCM_CHECK(size.height > 0 && size.width > 0, "FitSize: size must be positive");
  const double scale = std::min(
      1.0, static_cast<double>(max_long_side) / std::max(size.height, size.width));
  auto side = [&](int64_t s) {
    const double v = s * scale;
    if (multiple <= 1) return std::max<int64_t>(1, std::llround(v));
    return std::max<int64_t>(multiple, std::llround(v / multiple) * multiple);
  };
  return {side(size.height), side(size.width)};
}

ResizedView ResizeView(const torch::Tensor& image, const torch::Tensor& depth,
                       const torch::Tensor& K, ImageSize to) {
  torch::NoGradGuard no_grad;
  namespace F = torch::nn::functional;
  RCM_CHECK(image.dim() == 2 && depth.dim() == 2 && image.sizes() == depth.sizes(),
            "ResizeView: image and depth must be [H, W] of one size, got ", image.sizes(), " and ",
            depth.sizes());
  const ImageSize from{image.size(0), image.size(1)};
  ResizedView out;
  out.K = ScaleIntrinsics(K, from, to);
  if (from.height == to.height && from.width == to.width) {
    out.image = image;
    out.depth = depth.to(torch::kFloat);
    return out;
  }
  const std::vector<int64_t> size = {to.height, to.width};
  const bool shrink = to.height <= from.height && to.width <= from.width;
  auto img = image.to(torch::kFloat).view({1, 1, from.height, from.width});
  img = shrink ? F::interpolate(img, F::InterpolateFuncOptions().size(size).mode(torch::kArea))
               : F::interpolate(img, F::InterpolateFuncOptions()
                                         .size(size)
                                         .mode(torch::kBilinear)
                                         .align_corners(false));
  img = img.view({to.height, to.width});
  out.image = image.scalar_type() == torch::kUInt8
                  ? img.round().clamp(0, 255).to(torch::kUInt8)
                  : img.to(image.scalar_type());
  // Nearest: source pixel floor((x' + 0.5) / sx), the pixel whose area holds
  // the new pixel's centre.
  auto index = [](int64_t n_to, int64_t n_from) {
    const auto x = (torch::arange(n_to, torch::kDouble) + 0.5) * (static_cast<double>(n_from) / n_to);
    return x.floor().to(torch::kLong).clamp(0, n_from - 1);
  };
  const auto rows = index(to.height, from.height), cols = index(to.width, from.width);
  out.depth = depth.to(torch::kFloat).index_select(0, rows).index_select(1, cols).contiguous();
  return out;
}

void DepthPairOptions::Check() const {
  RCM_CHECK(max_long_side >= 16, "max_long_side must be >= 16, got ", max_long_side);
  photometric_options.Check();
}

DepthPairSource::DepthPairSource(std::shared_ptr<const DepthPairSet> pairs,
                                 DepthPairOptions options)
    : pairs_(std::move(pairs)), options_(std::move(options)) {
  options_.Check();
  RCM_CHECK(pairs_ != nullptr && pairs_->size() > 0, "DepthPairSource needs at least one pair",
            pairs_ != nullptr && !pairs_->source.empty() ? " (pack " + pairs_->source + ")"
                                                         : std::string());
  for (const auto& r : pairs_->pairs) r.Check();
}

int64_t DepthPairSource::size() const { return pairs_->size(); }

std::string DepthPairSource::Describe() const {
  std::ostringstream os;
  os << "depth pairs: " << size() << " pairs"
     << (pairs_->source.empty() ? "" : " from " + pairs_->source) << ", long side <= "
     << options_.max_long_side << ", random swap " << (options_.random_swap ? "on" : "off")
     << ", photometric " << (options_.photometric ? "on" : "off")
     << (options_.sparse_depth ? ", sparse depth (points without depth ignored)" : "");
  return os.str();
}

TrainingPair DepthPairSource::Get(int64_t index, at::Generator& generator) const {
  torch::NoGradGuard no_grad;
  RCM_CHECK(index >= 0 && index < size(), "pair index ", index, " is outside [0, ", size(), ")");
  const DepthPairRecord& r = pairs_->pairs[index];
  const bool swap = torch::rand({1}, generator, torch::kDouble).item<double>() < 0.5 &&
                    options_.random_swap;
  const auto T_1to0 = torch::inverse(r.T_0to1);
  const ResizedView v0 = ResizeView(
      r.image0, r.depth0, r.K0, FitSize({r.image0.size(0), r.image0.size(1)}, options_.max_long_side, 16));
  const ResizedView v1 = ResizeView(
      r.image1, r.depth1, r.K1, FitSize({r.image1.size(0), r.image1.size(1)}, options_.max_long_side, 16));
  const ResizedView& a = swap ? v1 : v0;
  const ResizedView& b = swap ? v0 : v1;
  TrainingPair pair;
  pair.image0 = (a.image.to(torch::kFloat) / 255.0).unsqueeze(0);
  pair.image1 = (b.image.to(torch::kFloat) / 255.0).unsqueeze(0);
  if (options_.photometric) {
    pair.image0 = ApplyPhotometric(pair.image0, options_.photometric_options, generator);
    pair.image1 = ApplyPhotometric(pair.image1, options_.photometric_options, generator);
  }
  pair.geometry = PairGeometry::FromDepth(a.depth, b.depth, a.K, b.K, swap ? T_1to0 : r.T_0to1,
                                          swap ? r.T_0to1 : T_1to0);
  pair.geometry.sparse_depth = options_.sparse_depth;
  pair.name = swap ? r.name + " (swapped)" : r.name;
  return pair;
}

}  // namespace rcm
