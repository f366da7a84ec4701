#include "rcm/train/forward.h"

#include "rcm/util/check.h"

namespace rcm {

void TrainingForwardOptions::Check() const {
  inference.Check();
  RCM_CHECK(pad_keypoints_to >= 0, "pad_keypoints_to must be >= 0, got ", pad_keypoints_to);
  if (detector_labels) detector_labels->Check();
}

void BatchLossOptions::Check() const {
  supervision.Check();
  loss.Check();
  if (fine_sampling) fine_sampling->Check();
}

namespace {

// Tops `kp` up to `count` points (PadPoints) with score 0.
Keypoints PadKeypoints(const Keypoints& kp, int64_t count, ImageSize valid, int64_t border,
                       at::Generator generator) {
  const int64_t missing = count - kp.xy.size(0);
  if (missing <= 0) return kp;
  Keypoints out;
  out.xy = PadPoints(kp.xy, count, valid, border, generator);
  out.scores = torch::cat({kp.scores, torch::zeros({missing}, kp.scores.options())});
  return out;
}

}  // namespace

torch::Tensor PadPoints(const torch::Tensor& xy, int64_t count, ImageSize valid, int64_t border,
                        at::Generator generator) {
  const int64_t missing = count - xy.size(0);
  if (missing <= 0) return xy;
  const int64_t w = valid.width - 2 * border, h = valid.height - 2 * border;
  RCM_CHECK(w > 0 && h > 0, "image ", valid.height, "x", valid.width,
            " is too small for keypoints ", border, " px from the border");
  const auto x = torch::randint(w, {missing}, generator, torch::kLong) + border;
  const auto y = torch::randint(h, {missing}, generator, torch::kLong) + border;
  return torch::cat({xy, torch::stack({x, y}, 1).to(xy.options())});
}

std::vector<CoarsePass> ForwardCoarse(RcmModelImpl& model, const torch::Tensor& images0,
                                      const torch::Tensor& images1,
                                      const TrainingForwardOptions& options,
                                      at::Generator generator,
                                      const std::vector<std::optional<bool>>& force_switch,
                                      const std::vector<ImageSize>& valid0,
                                      const std::vector<ImageSize>& valid1) {
  options.Check();
  RCM_CHECK(images0.dim() == 4 && images0.size(1) == 1 && images0.sizes() == images1.sizes(),
            "image batches must be [B, 1, H, W] of one size, got ", images0.sizes(), " and ",
            images1.sizes());
  const int64_t batch = images0.size(0);
  const int64_t c = model.config.coarse_stride();
  const ImageSize full{images0.size(2), images0.size(3)};
  RCM_CHECK(full.height % c == 0 && full.width % c == 0, "image size ", full.height, "x",
            full.width, " is not a multiple of ", c);
  RCM_CHECK(force_switch.empty() || static_cast<int64_t>(force_switch.size()) == batch,
            "force_switch needs ", batch, " entries");
  RCM_CHECK(valid0.empty() || static_cast<int64_t>(valid0.size()) == batch, "valid0 needs ",
            batch, " sizes");
  RCM_CHECK(valid1.empty() || static_cast<int64_t>(valid1.size()) == batch, "valid1 needs ",
            batch, " sizes");
  const auto& inference = options.inference;

  const auto f = model.extractor->Forward(torch::cat({images0, images1}, 0), inference.nms_radius);
  const auto probs = model.extractor->EstimateScale(f.cDa.narrow(0, 0, batch),
                                                    f.cDa.narrow(0, batch, batch));
  const auto decisions = (probs.select(1, 0) > 0.5).to(torch::kCPU);
  torch::Tensor labels;  // [2B, H/8, W/8], images0 then images1
  if (options.detector_labels) {
    std::vector<std::pair<int64_t, int64_t>> valid;
    for (int64_t i = 0; i < 2 * batch; ++i) {
      const auto& v = i < batch ? valid0 : valid1;
      const ImageSize s = v.empty() ? full : v[i % batch];
      valid.emplace_back(s.height, s.width);
    }
    labels = CornerLabels(torch::cat({images0, images1}, 0), *options.detector_labels, valid);
  }

  const std::vector<ImageFeatures> per_image = f.Split();
  std::vector<CoarsePass> passes;
  for (int64_t b = 0; b < batch; ++b) {
    CoarsePass pass;
    pass.switch_probs = probs[b];
    pass.switched = !force_switch.empty() && force_switch[b].has_value()
                        ? *force_switch[b]
                        : decisions[b].item<bool>();
    const ImageFeatures& src = per_image[pass.switched ? batch + b : b];
    const ImageFeatures& tgt = per_image[pass.switched ? b : batch + b];
    const ImageSize v0 = valid0.empty() ? full : valid0[b];
    const ImageSize v1 = valid1.empty() ? full : valid1[b];
    const ImageSize valid_s = pass.switched ? v1 : v0, valid_t = pass.switched ? v0 : v1;
    pass.source_size = pass.target_size = full;
    const auto fopts = src.scores.options();
    if (labels.defined()) {
      const auto rows = torch::tensor({b, batch + b}, torch::TensorOptions(torch::kLong).device(labels.device()));
      pass.detector_logits = f.logits.index_select(0, rows);
      pass.detector_labels = labels.index_select(0, rows);
    }

    Keypoints kp = SelectKeypoints(src.scores.select(0, 0), valid_s.height, valid_s.width,
                                   inference);
    if (options.pad_keypoints_to > 0) {
      kp = PadKeypoints(kp, options.pad_keypoints_to, valid_s, inference.remove_borders,
                        generator);
    }
    pass.keypoints0 = kp.xy;
    pass.scores0 = kp.scores;

    const TargetGrid grid = TargetGrid::For(full, c);
    pass.grid_cols = grid.cols;
    pass.keypoints1 = grid.Points(fopts);
    const auto gx = pass.keypoints1.select(1, 0).to(torch::kLong);
    const auto gy = pass.keypoints1.select(1, 1).to(torch::kLong);
    pass.scores1 = tgt.scores.select(0, 0).index({gy, gx});
    torch::Tensor mask1;
    if (valid_t.height < full.height || valid_t.width < full.width) {
      mask1 = ((gy < valid_t.height) & (gx < valid_t.width)).unsqueeze(0);
    }
    pass.feat_f_source = src.feat_f;
    pass.feat_f_target = tgt.feat_f;
    const int64_t hw = grid.rows * grid.cols;
    const auto desc1 = model.extractor->DenseDescriptors(tgt);
    const auto long_opts = fopts.dtype(torch::kLong);
    if (kp.xy.size(0) == 0) {
      for (int l = 0; l < AttentionGnnImpl::kLayers; ++l) {
        pass.assignments.push_back(torch::zeros({0, hw + 1}, fopts));
      }
      pass.desc0 = torch::zeros({1, 256, 0}, fopts);
      pass.desc1 = desc1;
      pass.i_ids = pass.j_ids = torch::empty({0}, long_opts);
      pass.mconf = torch::empty({0}, fopts);
      passes.push_back(std::move(pass));
      continue;
    }
    const auto desc0 = model.extractor->SparseDescriptors(src, kp.xy);
    std::vector<std::pair<torch::Tensor, torch::Tensor>> layers;
    std::tie(pass.desc0, pass.desc1) =
        model.Attend(desc0, kp.xy, kp.scores, full, desc1, pass.keypoints1, pass.scores1, full,
                     mask1, inference, &layers);
    for (const auto& layer : layers) {
      pass.assignments.push_back(
          model.assign(layer.first, layer.second, model.dustbin, mask1).select(0, 0));
    }
    const auto summary = SummarizeAssignment(pass.assignments.back().detach());
    pass.i_ids = torch::nonzero(summary.best_p > inference.match_threshold).select(1, 0);
    pass.j_ids = summary.best_j.index({pass.i_ids});
    pass.mconf = summary.best_p.index({pass.i_ids});
    passes.push_back(std::move(pass));
  }
  return passes;
}

CheckedMatches CheckMatches(const ModelConfig& config, const CoarsePass& pass,
                            const torch::Tensor& expec_f, const PairGeometry& geometry,
                            double precision_px) {
  CheckedMatches out;
  out.source = pass.keypoints0.index({pass.i_ids});
  out.target =
      pass.keypoints1.index({pass.j_ids}) + expec_f.narrow(1, 0, 2) * config.fine_reach();
  const Warp w = WarpPoints(geometry, out.source, pass.switched ? 1 : 0);
  out.correct = w.valid & ((w.points - out.target).norm(2, 1) < precision_px);
  out.counted = geometry.has_depth() ? w.valid : torch::ones_like(w.valid);
  return out;
}

torch::Tensor ForwardFine(RcmModelImpl& model, const CoarsePass& pass, const torch::Tensor& i_ids,
                          const torch::Tensor& j_ids) {
  RCM_CHECK(i_ids.dim() == 1 && i_ids.sizes() == j_ids.sizes(),
            "i_ids and j_ids must be [M] each, got ", i_ids.sizes(), " and ", j_ids.sizes());
  if (i_ids.size(0) == 0) return torch::zeros({0, 3}, pass.feat_f_source.options());
  return model.Refine(pass.feat_f_source, pass.feat_f_target, pass.desc0, pass.desc1,
                      pass.keypoints0, i_ids, j_ids, pass.grid_cols);
}

BatchLosses ComputeBatchLosses(RcmModelImpl& model, const std::vector<CoarsePass>& passes,
                               const std::vector<PairGeometry>& geometry,
                               const BatchLossOptions& options, at::Generator generator) {
  options.Check();
  RCM_CHECK(!passes.empty(), "no pairs");
  RCM_CHECK(geometry.size() == passes.size(), "got ", geometry.size(), " geometries for ",
            passes.size(), " pairs");
  RCM_CHECK(options.supervision.coarse_stride == model.config.coarse_stride() &&
                options.supervision.fine_window == model.config.fine_window(),
            "supervision options do not fit the model (use SupervisionOptions::For)");
  BatchLosses out;
  std::vector<std::vector<torch::Tensor>> assignments(passes[0].assignments.size());
  std::vector<torch::Tensor> labels, expec_f, expec_f_gt, probs, spv_scale, switch_valid;
  std::vector<torch::Tensor> det_logits, det_labels;
  for (size_t b = 0; b < passes.size(); ++b) {
    const CoarsePass& pass = passes[b];
    PairSupervision s;
    {
      torch::NoGradGuard no_grad;
      s.targets = SupervisePair(geometry[b], pass.switched, pass.keypoints0.detach(),
                                pass.target_size, options.supervision, generator);
      if (options.fine_sampling) {
        const FineSamples fs = SampleFineMatches(pass.i_ids, pass.j_ids, s.targets.coarse.i_ids,
                                                 s.targets.coarse.j_ids, *options.fine_sampling,
                                                 generator);
        s.fine_i_ids = fs.i_ids;
        s.fine_j_ids = fs.j_ids;
        s.fine_num_predicted = fs.num_predicted;
      } else {
        s.fine_i_ids = pass.i_ids;
        s.fine_j_ids = pass.j_ids;
        s.fine_num_predicted = pass.i_ids.size(0);
      }
      s.expec_f_gt = ComputeFineTargets(s.targets.coarse.warped, s.fine_i_ids, s.fine_j_ids,
                                        s.targets.grid, options.supervision);
    }
    s.expec_f = ForwardFine(model, pass, s.fine_i_ids, s.fine_j_ids);

    RCM_CHECK(pass.assignments.size() == assignments.size(), "pairs differ in layer count");
    for (size_t l = 0; l < assignments.size(); ++l) assignments[l].push_back(pass.assignments[l]);
    labels.push_back(s.targets.coarse.labels);
    expec_f.push_back(s.expec_f);
    expec_f_gt.push_back(s.expec_f_gt);
    probs.push_back(pass.switch_probs);
    spv_scale.push_back(s.targets.switch_.spv_scale.to(pass.switch_probs.device()));
    switch_valid.push_back(torch::tensor(s.targets.switch_.valid).to(pass.switch_probs.device()));
    if (options.loss.detector_weight > 0) {
      RCM_CHECK(pass.detector_logits.defined(),
                "the detector loss needs passes with detector labels "
                "(TrainingForwardOptions::detector_labels)");
      det_logits.push_back(pass.detector_logits);
      det_labels.push_back(pass.detector_labels);
    }
    out.pairs.push_back(std::move(s));
  }
  const auto coarse = ComputeCoarseLoss(assignments, labels, options.loss);
  const auto loss_f = ComputeFineLoss(torch::cat(expec_f), torch::cat(expec_f_gt), options.loss);
  const auto loss_s = ComputeSwitchLoss(torch::stack(probs), torch::stack(spv_scale),
                                        torch::stack(switch_valid), options.loss);
  torch::Tensor loss_d;
  if (!det_logits.empty()) loss_d = ComputeDetectorLoss(torch::cat(det_logits), torch::cat(det_labels));
  out.losses = CombineLosses(coarse, loss_f, loss_s, options.loss, loss_d);
  return out;
}

}  // namespace rcm
