#include "rcm/model/rcm_model.h"

#include <cstring>
#include <fstream>

#include "rcm/io/safetensors.h"
#include "rcm/util/check.h"

namespace rcm {

namespace nn = torch::nn;

RcmModelImpl::RcmModelImpl(const ModelConfig& cfg) : config(cfg) {
  extractor = register_module("extractor", Extractor(config));
  kenc = register_module("kenc", KeypointEncoder());
  gnn = register_module("gnn", AttentionGnn());
  assign = register_module("assign", Assignment());
  gnn_fine = register_module("gnn_fine", FineGnn());
  dustbin = register_parameter("dustbin", torch::zeros({1, 256, 1}));
  down_proj = register_module("down_proj", nn::Linear(256, 64));
  merge_feat = register_module("merge_feat", nn::Linear(128, 64));
}

std::pair<torch::Tensor, torch::Tensor> RcmModelImpl::Attend(
    const torch::Tensor& desc0, const torch::Tensor& kpts0, const torch::Tensor& scores0,
    ImageSize size0, const torch::Tensor& desc1, const torch::Tensor& kpts1,
    const torch::Tensor& scores1, ImageSize size1, const torch::Tensor& mask1,
    const InferenceOptions& options,
    std::vector<std::pair<torch::Tensor, torch::Tensor>>* all_layers) {
  const auto d0 = desc0 + kenc(kpts0, scores0, size0.height, size0.width);
  const auto d1 = desc1 + kenc(kpts1, scores1, size1.height, size1.width);
  return gnn(d0, d1, torch::Tensor(), mask1, AttentionSettingsOf(options), all_layers);
}

torch::Tensor RcmModelImpl::Refine(const torch::Tensor& feat_f_source,
                                   const torch::Tensor& feat_f_target, const torch::Tensor& desc0,
                                   const torch::Tensor& desc1, const torch::Tensor& keypoints0,
                                   const torch::Tensor& i_ids, const torch::Tensor& j_ids,
                                   int64_t grid_w) {
  const int64_t w = config.fine_window();
  const int64_t r = config.coarse_stride() / 2;  // grid step in fine pixels
  const auto k0 = keypoints0.index({i_ids});
  // Source: the stride-2 feature under the keypoint.
  const auto sy = torch::floor(k0.select(1, 1) / 2).to(torch::kLong);
  const auto sx = torch::floor(k0.select(1, 0) / 2).to(torch::kLong);
  auto f_s = feat_f_source.select(0, 0).index({torch::indexing::Slice(), sy, sx}).t();  // [M, 64]
  // Target: the w×w window around the grid point.
  auto f_t = GatherWindows(feat_f_target, torch::div(j_ids, grid_w, "floor") * r,
                           torch::remainder(j_ids, grid_w) * r, w);  // [M, w², 64]
  const auto c0 = down_proj(desc0.select(0, 0).t().index({i_ids}));
  const auto c1 = down_proj(desc1.select(0, 0).t().index({j_ids}));
  f_s = merge_feat(torch::cat({f_s, c0}, -1));
  f_t = merge_feat(torch::cat({f_t, c1.unsqueeze(1).expand({-1, w * w, -1})}, -1));
  std::tie(f_s, f_t) = gnn_fine(f_s, f_t, w);
  return FineExpectation(f_s, f_t, w);
}

namespace {
// Output tensors of a pair without matches (zero keypoints or none assigned).
void SetEmptyMatches(PairOutput& out, const torch::TensorOptions& float_options) {
  const auto long_options = float_options.dtype(torch::kLong);
  out.i_ids = torch::empty({0}, long_options);
  out.j_ids = torch::empty({0}, long_options);
  out.mconf = torch::empty({0}, float_options);
  out.mkpts0_c = out.mkpts1_c = out.mkpts0_f = out.mkpts1_f = torch::empty({0, 2}, float_options);
  out.expec_f = torch::empty({0, 3}, float_options);
}
}  // namespace

PairOutput RcmModelImpl::MatchFeatures(const ImageFeatures& f0, const ImageFeatures& f1,
                                       const torch::Tensor& switch_probs, ImageSize valid0,
                                       ImageSize valid1, const InferenceOptions& options,
                                       const torch::Tensor& given0) {
  PairOutput out;
  out.switch_probs = switch_probs;
  out.switched = !given0.defined() && !options.keep_image0_source &&
                 switch_probs[0].item<float>() > 0.5f;
  const ImageFeatures& src = out.switched ? f1 : f0;
  const ImageFeatures& tgt = out.switched ? f0 : f1;
  const ImageSize valid_s = out.switched ? valid1 : valid0;
  const ImageSize valid_t = out.switched ? valid0 : valid1;
  const ImageSize size_s{src.scores.size(1), src.scores.size(2)};
  const ImageSize size_t{tgt.scores.size(1), tgt.scores.size(2)};
  const int64_t c = config.coarse_stride();
  const auto fopts = src.scores.options();

  // §4 sparse branch: detected, or given (inside the valid region, with the
  // detector's score at the nearest pixel).
  Keypoints kp;
  if (given0.defined()) {
    const auto xy = given0.to(fopts);
    const auto x = xy.select(1, 0), y = xy.select(1, 1);
    const auto inside = (x >= 0) & (y >= 0) & (x <= valid_s.width - 1) & (y <= valid_s.height - 1);
    kp.xy = xy.index({inside}).contiguous();
    const auto px = kp.xy.select(1, 0).round().to(torch::kLong);
    const auto py = kp.xy.select(1, 1).round().to(torch::kLong);
    kp.scores = src.scores.select(0, 0).index({py, px});
  } else {
    kp = SelectKeypoints(src.scores.select(0, 0), valid_s.height, valid_s.width, options);
  }
  out.keypoints0 = kp.xy;
  out.scores0 = kp.scores;
  // §5 dense branch: the grid of the target, its scores and padding mask.
  const int64_t hc = size_t.height / c, wc = size_t.width / c;
  const auto gy = torch::arange(hc, fopts.dtype(torch::kLong)).mul(c);
  const auto gx = torch::arange(wc, fopts.dtype(torch::kLong)).mul(c);
  const auto yy = gy.view({-1, 1}).expand({hc, wc}).reshape({-1});
  const auto xx = gx.view({1, -1}).expand({hc, wc}).reshape({-1});
  out.keypoints1 = torch::stack({xx, yy}, 1).to(fopts.dtype());
  out.scores1 = tgt.scores.select(0, 0).index({yy, xx});
  torch::Tensor mask1;
  if (valid_t.height < size_t.height || valid_t.width < size_t.width) {
    out.grid_mask = (yy < valid_t.height) & (xx < valid_t.width);
    mask1 = out.grid_mask.unsqueeze(0);
  }
  const auto desc1 = extractor->DenseDescriptors(tgt);
  out.descriptors1 = desc1.select(0, 0);
  if (kp.xy.size(0) == 0) {
    out.descriptors0 = torch::empty({256, 0}, fopts);
    SetEmptyMatches(out, fopts);
    return out;
  }
  const auto desc0 = extractor->SparseDescriptors(src, kp.xy);
  out.descriptors0 = desc0.select(0, 0);

  // §6 attention, §7 assignment.
  torch::Tensor d0, d1;
  std::tie(d0, d1) = Attend(desc0, kp.xy, kp.scores, size_s, desc1, out.keypoints1, out.scores1,
                            size_t, mask1, options);
  out.desc0 = d0.select(0, 0);
  out.desc1 = d1.select(0, 0);
  AssignAndRefine(out, src, tgt, d0, d1, mask1, wc, options);
  return out;
}

void RcmModelImpl::AssignAndRefine(PairOutput& out, const ImageFeatures& src,
                                   const ImageFeatures& tgt, const torch::Tensor& d0,
                                   const torch::Tensor& d1, const torch::Tensor& mask,
                                   int64_t grid_w, const InferenceOptions& options) {
  const auto fopts = out.keypoints0.options();
  const auto P = assign(d0, d1, dustbin, mask);
  const auto summary = SummarizeAssignment(P);
  out.assignment = {summary.best_j[0], summary.best_p[0], summary.dustbin_p[0], summary.row_sum[0]};
  out.i_ids = torch::nonzero(out.assignment.best_p > options.match_threshold).select(1, 0);
  if (options.peak_ratio < 1.f && out.i_ids.size(0) > 0) {
    out.i_ids = out.i_ids.index({PassesPeakRatio(P[0], out.assignment.best_j, out.assignment.best_p,
                                                 out.i_ids, grid_w, options.peak_ratio,
                                                 kPeakRatioRadius)});
  }
  if (out.i_ids.size(0) == 0) {
    SetEmptyMatches(out, fopts);
    return;
  }
  out.j_ids = out.assignment.best_j.index({out.i_ids});
  out.mconf = out.assignment.best_p.index({out.i_ids});
  out.mkpts0_c = out.keypoints0.index({out.i_ids});
  out.mkpts1_c = out.keypoints1.index({out.j_ids});

  // §8 fine refinement, then back to the caller's frame.
  out.expec_f = Refine(src.feat_f, tgt.feat_f, d0, d1, out.keypoints0, out.i_ids, out.j_ids,
                       grid_w);
  const double reach = config.fine_reach();
  const auto target = out.mkpts1_c + out.expec_f.narrow(1, 0, 2) * reach;
  out.mkpts0_f = out.switched ? target : out.mkpts0_c;
  out.mkpts1_f = out.switched ? out.mkpts0_c : target;
}

PairOutput RcmModelImpl::MatchAlongEpipolarLines(const PairOutput& first,
                                                 const ImageFeatures& f0,
                                                 const ImageFeatures& f1,
                                                 const torch::Tensor& fundamental, double band,
                                                 const InferenceOptions& options) {
  RCM_CHECK(fundamental.numel() == 9, "the fundamental matrix must be 3x3, got ",
            fundamental.sizes());
  RCM_CHECK(band > 0, "the epipolar band must be > 0 px, got ", band);
  PairOutput out = first;
  if (!first.desc0.defined() || first.keypoints0.size(0) == 0) return out;
  const ImageFeatures& src = out.switched ? f1 : f0;
  const ImageFeatures& tgt = out.switched ? f0 : f1;
  const auto fopts = out.keypoints0.options();
  // Lines in the target of the source points: F x0 (source image 0), Fᵀ x1.
  auto F = fundamental.to(fopts).reshape({3, 3});
  if (out.switched) F = F.t();
  const auto ones_s = torch::ones({out.keypoints0.size(0), 1}, fopts);
  const auto ones_t = torch::ones({out.keypoints1.size(0), 1}, fopts);
  const auto lines = torch::cat({out.keypoints0, ones_s}, 1).matmul(F.t());  // [N, 3]
  const auto norms = lines.narrow(1, 0, 2).norm(2, 1, true).clamp_min(1e-12);
  const auto grid = torch::cat({out.keypoints1, ones_t}, 1);  // [M, 3]
  auto mask = lines.matmul(grid.t()).abs_().div_(norms).le(band);  // [N, M]
  if (out.grid_mask.defined()) mask.logical_and_(out.grid_mask.unsqueeze(0));
  const int64_t wc = tgt.scores.size(2) / config.coarse_stride();
  AssignAndRefine(out, src, tgt, out.desc0.unsqueeze(0), out.desc1.unsqueeze(0),
                  mask.unsqueeze(0), wc, options);
  return out;
}

std::vector<PairOutput> RcmModelImpl::Match(const torch::Tensor& images0,
                                            const torch::Tensor& images1,
                                            const InferenceOptions& options,
                                            const std::vector<ImageSize>& valid0,
                                            const std::vector<ImageSize>& valid1) {
  options.Check();
  RCM_CHECK(images0.dim() == 4 && images0.sizes() == images1.sizes(),
            "image batches must be [B, 1, H, W] of one size, got ", images0.sizes(), " and ",
            images1.sizes());
  const int64_t b = images0.size(0);
  RCM_CHECK(valid0.empty() || static_cast<int64_t>(valid0.size()) == b, "valid0 needs ", b,
            " sizes");
  RCM_CHECK(valid1.empty() || static_cast<int64_t>(valid1.size()) == b, "valid1 needs ", b,
            " sizes");
  // The shared extractor runs on all first images, then all second images
  // (two batches rather than one keeps the full-resolution peak at half).
  const auto f0 = RunExtractor(images0, options);
  const auto f1 = RunExtractor(images1, options);
  const auto probs = extractor->EstimateScale(f0.cDa, f1.cDa);
  const ImageSize full{images0.size(2), images0.size(3)};
  const auto f0s = f0.Split(), f1s = f1.Split();
  std::vector<PairOutput> outputs;
  for (int64_t i = 0; i < b; ++i) {
    outputs.push_back(MatchFeatures(f0s[i], f1s[i], probs[i],
                                    valid0.empty() ? full : valid0[i],
                                    valid1.empty() ? full : valid1[i], options));
  }
  return outputs;
}

ImageFeatures RcmModelImpl::RunExtractor(const torch::Tensor& images,
                                         const InferenceOptions& options) {
  if (options.extractor_precision == Precision::kFloat32) {
    return extractor->Forward(images, options.nms_radius, options.encoder_strip_elements);
  }
  RCM_CHECK(images.device().is_cpu(), "bf16 precision runs on the CPU only; the images are on ",
            images.device());
  RCM_CHECK(!torch::GradMode::is_enabled(),
            "bf16 precision is for inference (under torch::InferenceMode or NoGradGuard): the "
            "bf16 extractor is a copy that does not train");
  auto fingerprint = WeightsFingerprint(*extractor);
  if (!extractor_bf16_ || fingerprint != extractor_bf16_source_) {
    // Ordinary tensors, not inference tensors: the copy's parameters are
    // written with set_data and may serve NoGrad callers too.
    c10::InferenceMode not_inference(false);
    extractor_bf16_ = Extractor(config);
    CopyWeightsAsBFloat16(*extractor, *extractor_bf16_);
    extractor_bf16_->eval();
    extractor_bf16_source_ = std::move(fingerprint);
  }
  ImageFeatures f =
      extractor_bf16_->Forward(images, options.nms_radius, options.encoder_strip_elements,
                               extractor.get());
  for (torch::Tensor* t : {&f.d1, &f.d2, &f.cDa, &f.d4, &f.feat_f, &f.x3}) {
    if (t->defined()) *t = t->to(torch::kFloat);
  }
  return f;
}

PairOutput RcmModelImpl::MatchPair(const torch::Tensor& image0, const torch::Tensor& image1,
                                   const InferenceOptions& options, ImageSize valid0,
                                   ImageSize valid1) {
  options.Check();
  RCM_CHECK(image0.dim() == 4 && image0.size(0) == 1 && image1.dim() == 4 && image1.size(0) == 1,
            "MatchPair takes [1, 1, H, W] images, got ", image0.sizes(), " and ", image1.sizes());
  if (valid0.height == 0) valid0 = {image0.size(2), image0.size(3)};
  if (valid1.height == 0) valid1 = {image1.size(2), image1.size(3)};
  if (image0.sizes() == image1.sizes())
    return Match(image0, image1, options, {valid0}, {valid1})[0];
  const auto f0 = RunExtractor(image0, options);
  const auto f1 = RunExtractor(image1, options);
  const auto probs = extractor->EstimateScale(f0.cDa, f1.cDa);
  return MatchFeatures(f0, f1, probs[0], valid0, valid1, options);
}

ImageFeatures RcmModelImpl::Extract(const torch::Tensor& image, const InferenceOptions& options) {
  options.Check();
  RCM_CHECK(image.dim() == 4 && image.size(0) == 1 && image.size(1) == 1,
            "Extract takes a [1, 1, H, W] image, got ", image.sizes());
  ImageFeatures f = RunExtractor(image, options);
  f.logits = torch::Tensor();  // training only; a cache of many images need not keep it
  return f;
}

PairOutput RcmModelImpl::MatchExtracted(const ImageFeatures& f0, const ImageFeatures& f1,
                                        const InferenceOptions& options, ImageSize valid0,
                                        ImageSize valid1) {
  options.Check();
  RCM_CHECK(f0.scores.defined() && f1.scores.defined() && f0.scores.size(0) == 1 &&
                f1.scores.size(0) == 1,
            "MatchExtracted takes the features of one image each");
  if (valid0.height == 0) valid0 = {f0.scores.size(1), f0.scores.size(2)};
  if (valid1.height == 0) valid1 = {f1.scores.size(1), f1.scores.size(2)};
  const auto probs = extractor->EstimateScale(f0.cDa, f1.cDa);
  return MatchFeatures(f0, f1, probs[0], valid0, valid1, options);
}

PairOutput RcmModelImpl::MatchWithKeypoints(const ImageFeatures& f0, const ImageFeatures& f1,
                                            const torch::Tensor& keypoints0,
                                            const InferenceOptions& options, ImageSize valid0,
                                            ImageSize valid1) {
  options.Check();
  RCM_CHECK(f0.scores.defined() && f1.scores.defined() && f0.scores.size(0) == 1 &&
                f1.scores.size(0) == 1,
            "MatchWithKeypoints takes the features of one image each");
  RCM_CHECK(keypoints0.dim() == 2 && keypoints0.size(1) == 2,
            "MatchWithKeypoints: keypoints0 must be [N, 2], got ", keypoints0.sizes());
  if (valid0.height == 0) valid0 = {f0.scores.size(1), f0.scores.size(2)};
  if (valid1.height == 0) valid1 = {f1.scores.size(1), f1.scores.size(2)};
  const auto probs = extractor->EstimateScale(f0.cDa, f1.cDa);
  return MatchFeatures(f0, f1, probs[0], valid0, valid1, options, keypoints0);
}

Variant DetectVariant(const std::map<std::string, torch::Tensor>& weights) {
  return weights.count("extractor.conv5a.weight") ? Variant::kRcmLite : Variant::kRcm;
}

std::map<std::string, torch::Tensor> ModelTensors(std::map<std::string, torch::Tensor> weights) {
  auto starts = [](const std::string& key, const char* prefix) {
    return key.rfind(prefix, 0) == 0;
  };
  // No module of the model is called "model", and every key of the authors'
  // checkpoints starts with "matcher.".
  bool any_model = false, all_matcher = !weights.empty();
  for (const auto& kv : weights) {
    any_model = any_model || starts(kv.first, kCheckpointModelPrefix);
    all_matcher = all_matcher && starts(kv.first, "matcher.");
  }
  const char* prefix = any_model ? kCheckpointModelPrefix : all_matcher ? "matcher." : "";
  if (*prefix == 0) return weights;
  std::map<std::string, torch::Tensor> stripped;
  for (auto& kv : weights) {
    if (starts(kv.first, prefix)) stripped[kv.first.substr(std::strlen(prefix))] = kv.second;
  }
  return stripped;
}

RcmModel BuildRcmModel(std::map<std::string, torch::Tensor> weights,
                       const std::string& source_name) {
  RCM_CHECK(!weights.empty(), "no tensors in ", source_name);
  weights = ModelTensors(std::move(weights));
  RcmModel model(ModelConfig(DetectVariant(weights)));
  LoadStateDict(*model, weights, source_name);
  model->extractor->UseChannelsLast();
  model->eval();
  return model;
}

RcmModel LoadRcmModel(const std::string& path, const torch::Device& device) {
  {
    std::ifstream in(path, std::ios::binary);
    RCM_CHECK(in.good(), "cannot open weights file ", path);
    char magic[2] = {0, 0};
    in.read(magic, 2);
    if (magic[0] == 'P' && magic[1] == 'K') {
      RCM_THROW(path,
                " is a PyTorch checkpoint (zip), not safetensors: convert it with "
                "scripts/convert_checkpoint.py");
    }
  }
  auto file = ReadSafetensors(path);
  auto model = BuildRcmModel(std::move(file.tensors), path);
  model->to(device);
  return model;
}

}  // namespace rcm
