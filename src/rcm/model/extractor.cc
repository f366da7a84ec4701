#include "rcm/model/extractor.h"

#include "rcm/util/check.h"

namespace rcm {

namespace F = torch::nn::functional;
namespace nn = torch::nn;
using torch::indexing::Slice;

std::vector<ImageFeatures> ImageFeatures::Split() const {
  const int64_t n = scores.size(0);
  auto split = [n](const torch::Tensor& t) {
    return t.defined() ? t.split(1, 0) : std::vector<torch::Tensor>(n);
  };
  const auto s = split(scores), a = split(d1), b = split(d2), c = split(cDa), d = split(d4),
             e = split(feat_f), l = split(logits), x = split(x3);
  std::vector<ImageFeatures> out;
  for (int64_t i = 0; i < n; ++i) out.push_back({s[i], a[i], b[i], c[i], d[i], e[i], l[i], x[i]});
  return out;
}

ExtractorImpl::ExtractorImpl(const ModelConfig& cfg) : config(cfg) {
  auto conv = [this](const char* name, int64_t in, int64_t out, int64_t k, int64_t groups = 1) {
    return register_module(name, Conv(in, out, k, groups));
  };
  // §1 SuperPoint encoder and heads.
  conv1a = conv("conv1a", 1, 64, 3);
  conv1b = conv("conv1b", 64, 64, 3);
  conv2a = conv("conv2a", 64, 64, 3);
  conv2b = conv("conv2b", 64, 64, 3);
  conv3a = conv("conv3a", 64, 128, 3);
  conv3b = conv("conv3b", 128, 128, 3);
  conv4a = conv("conv4a", 128, 128, 3);
  conv4b = conv("conv4b", 128, 128, 3);
  convPa = conv("convPa", 128, 256, 3);
  convPb = conv("convPb", 256, 65, 1);
  convDa = conv("convDa", 128, 256, 3);
  convDb = conv("convDb", 256, 256, 1);
  // §2 decoder.
  if (config.lite()) {
    conv5a = conv("conv5a", 256, 256, 3);
    conv5b = conv("conv5b", 256, 256, 3);
    up1 = register_module("up1", UpConv(256, 128));
    conv6a = conv("conv6a", 256, 128, 3);
    conv6b = conv("conv6b", 128, 128, 3);
    up2 = register_module("up2", UpConv(128, 128));
  } else {
    up2 = register_module("up2", UpConv(256, 128));
  }
  conv7a = conv("conv7a", 256, 128, 3);
  conv7b = conv("conv7b", 128, 128, 3);
  up3 = register_module("up3", UpConv(128, 64));
  conv8a = conv("conv8a", 128, 64, 3);
  conv8b = conv("conv8b", 64, 64, 3);
  cpe_f = conv("cpe_f", 64, 64, 3, 64);
  // §3 view switcher.
  convSa = conv("convSa", 256, 64, 3);
  convSb = conv("convSb", 64, 64, 3);
  scale = register_module(
      "scale",
      nn::Sequential(Conv(400, 64, 3), nn::BatchNorm2d(64), nn::ReLU(), nn::MaxPool2d(2),
                     Conv(64, 32, 3), nn::BatchNorm2d(32), nn::ReLU(), nn::MaxPool2d(2),
                     Conv(32, 16, 3), nn::BatchNorm2d(16), nn::ReLU(),
                     nn::AdaptiveAvgPool2d(nn::AdaptiveAvgPool2dOptions({1, 1})), Conv(16, 2, 1)));
  // §4–5 branch projections.
  if (config.lite()) lin0 = register_module("lin0", PointConv(256, 256));
  lin1 = register_module("lin1", PointConv(128, 128));
  lin2 = register_module("lin2", PointConv(64, 64));
  merge_c = register_module("merge_c", PointConv(config.lite() ? 704 : 448, 256));
}

torch::Tensor SimpleNms(const torch::Tensor& scores, int radius) {
  // A (2r+1)² max pool as a row pool then a column pool: the same maxima
  // (max is separable, and both pad with −inf), at 2(2r+1) instead of
  // (2r+1)² comparisons per pixel.
  auto max_pool = [radius](const torch::Tensor& x) {
    const int64_t k = 2 * radius + 1;
    const auto rows = F::max_pool2d(x, F::MaxPool2dFuncOptions({1, k}).stride(1).padding({0, radius}));
    return F::max_pool2d(rows, F::MaxPool2dFuncOptions({k, 1}).stride(1).padding({radius, 0}));
  };
  const auto zeros = torch::zeros_like(scores);
  auto keep = scores == max_pool(scores);
  for (int i = 0; i < 2; ++i) {
    const auto supp = max_pool(keep.to(scores.dtype())) > 0;
    const auto s2 = torch::where(supp, zeros, scores);
    keep = keep | ((s2 == max_pool(s2)) & supp.logical_not());
  }
  return torch::where(keep, scores, zeros);
}

void ExtractorImpl::UseChannelsLast() {
  torch::NoGradGuard no_grad;
  for (auto& p : parameters()) {
    if (p.dim() == 4) p.set_data(p.contiguous(torch::MemoryFormat::ChannelsLast));
  }
}

namespace {

// Two 3×3 convs with in-place ReLUs; one statement per step so that the
// large temporaries die early (they dominate peak memory).
torch::Tensor ConvBlock(nn::Conv2d& a, nn::Conv2d& b, const torch::Tensor& x) {
  auto y = a(x);
  y.relu_();
  y = b(y);
  y.relu_();
  return y;
}

torch::Tensor Pool2(const torch::Tensor& x) { return F::max_pool2d(x, F::MaxPool2dFuncOptions(2)); }

}  // namespace

torch::Tensor ExtractorImpl::EncodeHighResolution(const torch::Tensor& img, long strip_elements) {
  // x1 = block2(pool(block1(img))): each x1 row depends on 2 pooled rows on
  // either side (two 3×3 convs), i.e. on full-resolution rows 2 (a − 2) ..
  // 2 (b + 2), which depend on 2 more image rows each side. A strip of x1
  // rows [a, b) is computed from its image rows with zero padding only at
  // the true image border, and the rows the strip's own padding spoils (2 at
  // each inner edge, per level) are dropped.
  const int64_t h = img.size(2), w = img.size(3), half = h / 2;
  const int64_t per_row = img.size(0) * 64 * w;  // floats per full-resolution row
  const int64_t rows = strip_elements > 0 ? strip_elements / per_row / 2 : half;  // x1 rows
  if (rows >= half || rows < 8) return ConvBlock(conv2a, conv2b, Pool2(ConvBlock(conv1a, conv1b, img)));
  // Strips are written straight into the channels-last result (no concatenation).
  torch::Tensor out;
  for (int64_t a = 0; a < half; a += rows) {
    const int64_t b = std::min(half, a + rows);
    const int64_t p0 = std::max<int64_t>(0, a - 2), p1 = std::min(half, b + 2);  // pooled rows
    const int64_t i0 = std::max<int64_t>(0, 2 * p0 - 2), i1 = std::min(h, 2 * p1 + 2);  // image rows
    auto x0 = ConvBlock(conv1a, conv1b, img.narrow(2, i0, i1 - i0));
    x0 = Pool2(x0.narrow(2, 2 * p0 - i0, 2 * (p1 - p0)));
    const auto x1 = ConvBlock(conv2a, conv2b, x0);
    if (!out.defined()) {
      out = torch::empty({x1.size(0), x1.size(1), half, x1.size(3)},
                         x1.options().memory_format(torch::MemoryFormat::ChannelsLast));
    }
    out.narrow(2, a, b - a).copy_(x1.narrow(2, a - p0, b - a));
  }
  return out;
}

ImageFeatures ExtractorImpl::Forward(const torch::Tensor& img, int nms_radius, long strip_elements,
                                     ExtractorImpl* encoder) {
  RCM_CHECK(img.dim() == 4 && img.size(1) == 1, "images must be [B, 1, H, W], got ", img.sizes());
  const int64_t m = config.size_multiple();
  RCM_CHECK(img.size(2) % m == 0 && img.size(3) % m == 0, "image size ", img.size(3), "x",
            img.size(2), " is not a multiple of ", m);
  auto relu = [](const torch::Tensor& x) { return torch::relu(x); };
  auto pool = Pool2;
  auto block = ConvBlock;
  ImageFeatures f;
  // Channels-last (NHWC) convolutions run 2–3× faster on CPU here than NCHW
  // (measured 168 vs 46 GFLOP/s for the full-resolution 64→64 conv); the
  // maps stay channels-last through the network.
  ExtractorImpl& enc = encoder != nullptr ? *encoder : *this;
  const torch::Tensor x1e = enc.EncodeHighResolution(
      img.contiguous(torch::MemoryFormat::ChannelsLast), strip_elements);
  const auto x2e = block(enc.conv3a, enc.conv3b, pool(x1e));
  const auto x3e = block(enc.conv4a, enc.conv4b, pool(x2e));

  // Detector: softmax over 65 channels, drop "no keypoint", 8×8 depth-to-space.
  const auto logits = enc.convPb(relu(enc.convPa(x3e))).to(torch::kFloat);
  auto s = torch::softmax(logits, 1).narrow(1, 0, 64);
  const int64_t b = s.size(0), h = s.size(2), w = s.size(3);
  s = s.permute({0, 2, 3, 1})
          .reshape({b, h, w, 8, 8})
          .permute({0, 1, 3, 2, 4})
          .reshape({b, h * 8, w * 8});
  f.scores = SimpleNms(s, nms_radius);
  f.logits = logits;
  f.x3 = x3e;

  // The heads and decoder in this module's number format.
  const auto dtype = conv7a->weight.scalar_type();
  const auto x1 = x1e.to(dtype), x2 = x2e.to(dtype), x3 = x3e.to(dtype);
  f.cDa = DescriptorHead(x3);
  // Decoder, one step per statement (see `block`); concatenation is always
  // [encoder skip, upsampled].
  auto up_block = [&block](nn::Conv2d& a, nn::Conv2d& b, const torch::Tensor& skip, UpConv& up,
                           const torch::Tensor& low) {
    auto x = torch::cat({skip, up(low)}, 1);
    return block(a, b, x);
  };
  torch::Tensor d2;
  if (config.lite()) {
    f.d4 = LiteCoarseLevel(f.cDa);
    const auto d3 = up_block(conv6a, conv6b, x3, up1, f.d4);
    d2 = up_block(conv7a, conv7b, x2, up2, d3);
  } else {
    d2 = up_block(conv7a, conv7b, x2, up2, f.cDa);
  }
  f.d2 = d2;
  {
    auto x = torch::cat({x1, up3(d2)}, 1);
    x = conv8a(x);
    x.relu_();
    f.d1 = conv8b(x);  // no ReLU at the fine level
  }
  // In place on the convolution's output (its backward does not need it):
  // spares a fine-resolution allocation.
  f.feat_f = cpe_f(f.d1);
  f.feat_f.add_(f.d1);
  return f;
}

torch::Tensor ExtractorImpl::DescriptorHead(const torch::Tensor& x3) {
  return convDb(torch::relu(convDa(x3)));
}

torch::Tensor ExtractorImpl::LiteCoarseLevel(const torch::Tensor& cDa) {
  RCM_CHECK(config.lite(), "the 1/16 level d4 is RCM-Lite's only");
  return ConvBlock(conv5a, conv5b, Pool2(cDa));
}

torch::Tensor ExtractorImpl::EstimateScale(const torch::Tensor& cDa_a, const torch::Tensor& cDa_b) {
  // The switcher does not train the descriptor head (gradient stopped at cDa).
  auto branch = [this](const torch::Tensor& c) {
    const auto x = convSb(torch::relu(convSa(c.detach())));
    return F::adaptive_avg_pool2d(x, F::AdaptiveAvgPool2dFuncOptions({20, 20}));
  };
  const auto a = branch(cDa_a);  // [B, 64, 20, 20]
  const auto bb = branch(cDa_b);
  const int64_t n = a.size(0), c = a.size(1);
  // corr[b, 20·Y+X, y, x] = Σ_c a[b,c,y,x] · b[b,c,Y,X]
  const auto corr = BatchedMatmul(bb.reshape({n, c, 400}).transpose(1, 2), a.reshape({n, c, 400}))
                        .reshape({n, 400, 20, 20});
  return torch::softmax(scale->forward(corr).flatten(1), 1);
}

Keypoints SelectKeypoints(const torch::Tensor& scores, int64_t valid_h, int64_t valid_w,
                          const InferenceOptions& options) {
  RCM_CHECK(scores.dim() == 2, "score map must be [H, W], got ", scores.sizes());
  const int64_t border = options.remove_borders;
  Keypoints k;
  const auto region = scores.index({Slice(0, valid_h), Slice(0, valid_w)});
  const auto idx = torch::nonzero(region > options.keypoint_threshold);  // row-major
  auto ys = idx.select(1, 0), xs = idx.select(1, 1);
  const auto inside =
      (ys >= border) & (ys < valid_h - border) & (xs >= border) & (xs < valid_w - border);
  ys = ys.index({inside});
  xs = xs.index({inside});
  auto values = region.index({ys, xs});
  if (options.max_keypoints >= 0 && values.size(0) > options.max_keypoints) {
    auto top = torch::topk(values, options.max_keypoints);
    values = std::get<0>(top);
    const auto order = std::get<1>(top);
    ys = ys.index({order});
    xs = xs.index({order});
  }
  k.xy = torch::stack({xs, ys}, 1).to(scores.dtype());
  k.scores = values;
  return k;
}

torch::Tensor ExtractorImpl::SparseDescriptors(const ImageFeatures& f,
                                               const torch::Tensor& keypoints) {
  // Bilinear sampling (align_corners) at the keypoints, then L2 norm over channels.
  auto sample = [&](const torch::Tensor& map, double stride) {
    const double h = map.size(2), w = map.size(3);
    const auto x = keypoints.select(1, 0), y = keypoints.select(1, 1);
    const auto u = (x - stride / 2 + 0.5) * 2 / (w * stride - 1) - 1;
    const auto v = (y - stride / 2 + 0.5) * 2 / (h * stride - 1) - 1;
    const auto grid = torch::stack({u, v}, 1).view({1, 1, -1, 2});
    const auto s = F::grid_sample(map, grid,
                                  F::GridSampleFuncOptions()
                                      .mode(torch::kBilinear)
                                      .padding_mode(torch::kZeros)
                                      .align_corners(true))
                       .select(2, 0);  // [1, C, N]
    return F::normalize(s, F::NormalizeFuncOptions().dim(1));
  };
  std::vector<torch::Tensor> parts = {lin2(sample(f.d1, 2)), lin1(sample(f.d2, 4)),
                                      sample(f.cDa, 8)};
  if (config.lite()) parts.push_back(lin0(sample(f.d4, 16)));
  return merge_c(torch::cat(parts, 1));
}

torch::Tensor ExtractorImpl::DenseDescriptors(const ImageFeatures& f) {
  auto flat = [](const torch::Tensor& map, int64_t pool) {
    const auto p = pool > 1 ? F::avg_pool2d(map, F::AvgPool2dFuncOptions(pool)) : map;
    return F::normalize(p.flatten(2), F::NormalizeFuncOptions().dim(1));
  };
  const int64_t k = config.lite() ? 2 : 1;  // pooling factor of cDa to the coarse grid
  std::vector<torch::Tensor> parts = {lin2(flat(f.d1, 4 * k)), lin1(flat(f.d2, 2 * k)),
                                      flat(f.cDa, k)};
  if (config.lite()) parts.push_back(lin0(flat(f.d4, 1)));
  return merge_c(torch::cat(parts, 1));
}

}  // namespace rcm
