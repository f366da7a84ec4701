#include "rcm/model/alike.h"

#include <utility>

#include "rcm/io/safetensors.h"
#include "rcm/util/check.h"

namespace rcm {
namespace {

namespace nn = torch::nn;
namespace F = torch::nn::functional;

nn::Conv2d Conv3x3(int64_t in, int64_t out) {
  return nn::Conv2d(nn::Conv2dOptions(in, out, 3).padding(1).bias(false));
}

nn::Conv2d Conv1x1(int64_t in, int64_t out, bool bias) {
  return nn::Conv2d(nn::Conv2dOptions(in, out, 1).bias(bias));
}

// Forward is const (it changes nothing), but LibTorch's modules call
// forward through non-const holders: ptr() gives the module itself.
template <typename Holder>
torch::Tensor Apply(const Holder& m, const torch::Tensor& x) {
  return m.ptr()->forward(x);
}

// BatchNorm with its running statistics, whatever the module's mode.
torch::Tensor FrozenBatchNorm(const nn::BatchNorm2d& bn, const torch::Tensor& x) {
  return F::batch_norm(x, bn->running_mean, bn->running_var,
                       F::BatchNormFuncOptions()
                           .weight(bn->weight)
                           .bias(bn->bias)
                           .training(false)
                           .eps(bn->options.eps()));
}

torch::Tensor MaxPool(const torch::Tensor& x, int64_t k) {
  return F::max_pool2d(x, F::MaxPool2dFuncOptions(k).stride(k));
}

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

}  // namespace

std::string AlikeVariantName(AlikeVariant variant) {
  switch (variant) {
    case AlikeVariant::kAlikeN:
      return "alike-n";
    case AlikeVariant::kAlikeL:
      return "alike-l";
  }
  RCM_THROW("invalid AlikeVariant value ", static_cast<int>(variant));
}

AlikeVariant ParseAlikeVariant(const std::string& name) {
  if (name == "alike-n") return AlikeVariant::kAlikeN;
  if (name == "alike-l") return AlikeVariant::kAlikeL;
  RCM_THROW("unknown ALIKE variant '", name, "' (expected alike-n or alike-l)");
}

AlikeConvBlockImpl::AlikeConvBlockImpl(int64_t in, int64_t out)
    : conv1(register_module("conv1", Conv3x3(in, out))),
      conv2(register_module("conv2", Conv3x3(out, out))),
      bn1(register_module("bn1", nn::BatchNorm2d(out))),
      bn2(register_module("bn2", nn::BatchNorm2d(out))) {}

torch::Tensor AlikeConvBlockImpl::forward(const torch::Tensor& x) const {
  auto y = FrozenBatchNorm(bn1, Apply(conv1, x)).relu_();
  return FrozenBatchNorm(bn2, Apply(conv2, y)).relu_();
}

AlikeResBlockImpl::AlikeResBlockImpl(int64_t in, int64_t out)
    : conv1(register_module("conv1", Conv3x3(in, out))),
      conv2(register_module("conv2", Conv3x3(out, out))),
      downsample(register_module("downsample", Conv1x1(in, out, /*bias=*/true))),
      bn1(register_module("bn1", nn::BatchNorm2d(out))),
      bn2(register_module("bn2", nn::BatchNorm2d(out))) {}

torch::Tensor AlikeResBlockImpl::forward(const torch::Tensor& x) const {
  auto y = FrozenBatchNorm(bn1, Apply(conv1, x)).relu_();
  y = FrozenBatchNorm(bn2, Apply(conv2, y));
  return y.add_(Apply(downsample, x)).relu_();
}

AlikeImpl::AlikeImpl(const AlikeConfig& c) : config(c) {
  const int64_t q = c.dim() / 4;
  block1 = register_module("block1", AlikeConvBlock(3, c.c1()));
  block2 = register_module("block2", AlikeResBlock(c.c1(), c.c2()));
  block3 = register_module("block3", AlikeResBlock(c.c2(), c.c3()));
  block4 = register_module("block4", AlikeResBlock(c.c3(), c.c4()));
  conv1 = register_module("conv1", Conv1x1(c.c1(), q, false));
  conv2 = register_module("conv2", Conv1x1(c.c2(), q, false));
  conv3 = register_module("conv3", Conv1x1(c.c3(), q, false));
  conv4 = register_module("conv4", Conv1x1(c.c4(), q, false));
  if (!c.single_head()) convhead1 = register_module("convhead1", Conv1x1(c.dim(), c.dim(), false));
  convhead2 = register_module("convhead2", Conv1x1(c.dim(), c.dim() + 1, false));
}

AlikeOutput AlikeImpl::Forward(const torch::Tensor& rgb) const {
  RCM_CHECK(rgb.defined() && rgb.dim() == 4 && rgb.size(1) == 3,
            "ALIKE takes RGB images [B, 3, H, W], got ",
            rgb.defined() ? rgb.sizes() : torch::IntArrayRef{});
  RCM_CHECK(rgb.is_floating_point(), "ALIKE takes floating-point images in [0, 1], got ",
            rgb.scalar_type());
  const int64_t h = rgb.size(2), w = rgb.size(3);
  RCM_CHECK(h > 0 && w > 0 && rgb.size(0) > 0, "ALIKE: empty image batch ", rgb.sizes());
  const int64_t m = AlikeConfig::kSizeMultiple;
  const int64_t ph = (m - h % m) % m, pw = (m - w % m) % m;
  torch::Tensor x = ph || pw ? F::pad(rgb, F::PadFuncOptions({0, pw, 0, ph})) : rgb;
  if (channels_last_) x = x.contiguous(torch::MemoryFormat::ChannelsLast);
  const int64_t H = x.size(2), W = x.size(3);
  auto up = [H, W](const torch::Tensor& t) {
    return F::interpolate(t, F::InterpolateFuncOptions()
                                 .size(std::vector<int64_t>{H, W})
                                 .mode(torch::kBilinear)
                                 .align_corners(true));
  };

  // One statement per level so that the full-resolution temporaries die early.
  torch::Tensor x1 = Apply(block1, x);
  torch::Tensor x2 = Apply(block2, MaxPool(x1, 2));
  std::vector<torch::Tensor> f;
  f.push_back(Apply(conv1, x1).relu_());
  x1 = torch::Tensor();
  torch::Tensor x3 = Apply(block3, MaxPool(x2, 4));
  f.push_back(up(Apply(conv2, x2).relu_()));
  x2 = torch::Tensor();
  const torch::Tensor x4 = Apply(block4, MaxPool(x3, 4));
  f.push_back(up(Apply(conv3, x3).relu_()));
  x3 = torch::Tensor();
  f.push_back(up(Apply(conv4, x4).relu_()));
  torch::Tensor y = torch::cat(f, 1);
  f.clear();
  if (convhead1) y = Apply(convhead1, y).relu_();
  y = Apply(convhead2, y);
  if (ph || pw) y = y.narrow(2, 0, h).narrow(3, 0, w);

  const int64_t dim = config.dim();
  AlikeOutput out;
  out.descriptor_map = F::normalize(y.narrow(1, 0, dim), F::NormalizeFuncOptions().p(2).dim(1));
  out.scores_map = torch::sigmoid(y.narrow(1, dim, 1));
  return out;
}

void AlikeImpl::UseChannelsLast() {
  torch::NoGradGuard no_grad;
  for (auto& p : parameters()) {
    if (p.dim() == 4) p.set_data(p.contiguous(torch::MemoryFormat::ChannelsLast));
  }
  channels_last_ = true;
}

AlikeVariant DetectAlikeVariant(const std::map<std::string, torch::Tensor>& tensors,
                                const std::string& source_name) {
  const auto it = tensors.find("block1.conv1.weight");
  RCM_CHECK(it != tensors.end(), "weights '", source_name,
            "' are not ALIKE's: tensor 'block1.conv1.weight' is missing (an ALIKE file holds "
            "block1.conv1.weight ... convhead2.weight)");
  const torch::Tensor& t = it->second;
  for (AlikeVariant v : {AlikeVariant::kAlikeN, AlikeVariant::kAlikeL}) {
    if (t.dim() == 4 && t.size(0) == AlikeConfig(v).c1()) return v;
  }
  RCM_THROW("weights '", source_name, "': tensor 'block1.conv1.weight' has shape ", t.sizes(),
            ", expected [16, 3, 3, 3] (alike-n) or [32, 3, 3, 3] (alike-l)");
}

Alike BuildAlike(std::map<std::string, torch::Tensor> tensors, const std::string& source_name,
                 std::optional<AlikeVariant> expected) {
  RCM_CHECK(!tensors.empty(), "no tensors in ", source_name);
  const AlikeVariant variant = DetectAlikeVariant(tensors, source_name);
  if (expected && *expected != variant) {
    RCM_THROW("weights '", source_name, "' are ", AlikeVariantName(variant),
              " (tensor 'block1.conv1.weight' has shape ",
              tensors.at("block1.conv1.weight").sizes(), "), not ", AlikeVariantName(*expected));
  }
  Alike model{AlikeConfig(variant)};
  // The authors' files may hold the counters or not (ours do not).
  for (const auto& item : model->named_buffers()) {
    if (EndsWith(item.key(), ".num_batches_tracked") && tensors.count(item.key()) == 0) {
      tensors[item.key()] = torch::zeros_like(item.value());
    }
  }
  LoadStateDict(*model, tensors, source_name);
  model->eval();
  return model;
}

Alike LoadAlike(const std::string& path, const torch::Device& device,
                std::optional<AlikeVariant> expected) {
  Alike model = BuildAlike(ReadSafetensors(path).tensors, path, expected);
  model->to(device);
  return model;
}

void AlikeKeypointOptions::Check() const {
  if (radius < 1) RCM_THROW("AlikeKeypointOptions.radius must be >= 1, got ", radius);
  if (!(threshold >= 0.f && threshold < 1.f)) {
    RCM_THROW("AlikeKeypointOptions.threshold must be in [0, 1), got ", threshold);
  }
  if (max_keypoints <= 0) {
    RCM_THROW("AlikeKeypointOptions.max_keypoints must be > 0, got ", max_keypoints);
  }
  if (!(temperature > 0.f)) {
    RCM_THROW("AlikeKeypointOptions.temperature must be > 0, got ", temperature);
  }
}

torch::Tensor SampleAlikeDescriptors(const torch::Tensor& descriptor_map, const torch::Tensor& xy) {
  RCM_CHECK(descriptor_map.dim() == 3, "descriptor map must be [dim, H, W], got ",
            descriptor_map.sizes());
  RCM_CHECK(xy.dim() == 2 && xy.size(1) == 2, "positions must be [N, 2], got ", xy.sizes());
  const int64_t c = descriptor_map.size(0), h = descriptor_map.size(1), w = descriptor_map.size(2);
  if (xy.size(0) == 0) return torch::zeros({0, c}, descriptor_map.options());
  // align_corners: -1 and 1 are the centres of the first and last pixels.
  auto normalised = [](const torch::Tensor& v, int64_t n) {
    return n > 1 ? v * (2.0 / (n - 1)) - 1.0 : torch::zeros_like(v);
  };
  const auto p = xy.to(descriptor_map.device(), descriptor_map.scalar_type());
  const auto grid = torch::stack({normalised(p.select(1, 0), w), normalised(p.select(1, 1), h)}, 1)
                        .view({1, 1, -1, 2});
  const auto sampled = F::grid_sample(descriptor_map.unsqueeze(0), grid,
                                      F::GridSampleFuncOptions()
                                          .mode(torch::kBilinear)
                                          .padding_mode(torch::kBorder)
                                          .align_corners(true));  // [1, c, 1, N]
  return F::normalize(sampled.view({c, -1}).t(), F::NormalizeFuncOptions().p(2).dim(1));
}

std::vector<AlikeKeypoints> DetectAlikeKeypoints(const AlikeOutput& output,
                                                 const AlikeKeypointOptions& options) {
  options.Check();
  const torch::Tensor& scores = output.scores_map;
  RCM_CHECK(scores.defined() && scores.dim() == 4 && scores.size(1) == 1,
            "scores_map must be [B, 1, H, W], got ",
            scores.defined() ? scores.sizes() : torch::IntArrayRef{});
  RCM_CHECK(output.descriptor_map.defined() && output.descriptor_map.dim() == 4 &&
                output.descriptor_map.size(0) == scores.size(0) &&
                output.descriptor_map.size(2) == scores.size(2) &&
                output.descriptor_map.size(3) == scores.size(3),
            "descriptor_map must be [B, dim, H, W] with scores_map's B, H, W");
  torch::NoGradGuard no_grad;
  const int64_t r = options.radius, k = 2 * r + 1;
  const int64_t h = scores.size(2), w = scores.size(3), b = options.effective_border();
  const auto local_max = F::max_pool2d(scores, F::MaxPool2dFuncOptions(k).stride(1).padding(r));
  auto keep = (scores == local_max) & (scores > options.threshold);
  keep = keep.select(1, 0);  // [B, H, W]
  if (b > 0) {
    keep.narrow(1, 0, std::min(b, h)).fill_(false);
    keep.narrow(1, std::max<int64_t>(h - b, 0), std::min(b, h)).fill_(false);
    keep.narrow(2, 0, std::min(b, w)).fill_(false);
    keep.narrow(2, std::max<int64_t>(w - b, 0), std::min(b, w)).fill_(false);
  }
  // Window offsets, row-major: dx varies fastest.
  const auto range = torch::arange(-r, r + 1, scores.options().dtype(torch::kLong));
  const auto dy = range.repeat_interleave(k), dx = range.repeat({k});
  const auto dyf = dy.to(scores.scalar_type()), dxf = dx.to(scores.scalar_type());

  std::vector<AlikeKeypoints> result;
  for (int64_t i = 0; i < scores.size(0); ++i) {
    const auto s_flat = scores[i][0].reshape({-1});
    auto idx = keep[i].reshape({-1}).nonzero().squeeze(1);  // ascending pixel index
    auto s = s_flat.index_select(0, idx);
    const auto order = std::get<1>(s.sort(/*stable=*/true, /*dim=*/0, /*descending=*/true));
    const int64_t n = std::min<int64_t>(options.max_keypoints, order.size(0));
    idx = idx.index_select(0, order.narrow(0, 0, n));
    s = s.index_select(0, order.narrow(0, 0, n));
    const auto y0 = idx.div(w, "floor"), x0 = idx.remainder(w);
    // The (2r + 1)² scores around each maximum (clamped at the edge when the
    // border is smaller than the radius).
    const auto wy = (y0.unsqueeze(1) + dy.unsqueeze(0)).clamp(0, h - 1);
    const auto wx = (x0.unsqueeze(1) + dx.unsqueeze(0)).clamp(0, w - 1);
    const auto patch = s_flat.index_select(0, (wy * w + wx).reshape({-1})).view({n, k * k});
    const auto weights = torch::softmax(
        (patch - std::get<0>(patch.max(1, /*keepdim=*/true))) / options.temperature, 1);
    const auto xy = torch::stack({x0.to(scores.scalar_type()) + (weights * dxf).sum(1),
                                  y0.to(scores.scalar_type()) + (weights * dyf).sum(1)},
                                 1);
    AlikeKeypoints kp;
    kp.keypoints = xy;
    kp.scores = s;
    kp.descriptors = SampleAlikeDescriptors(output.descriptor_map[i], xy);
    result.push_back(std::move(kp));
  }
  return result;
}

}  // namespace rcm
