#include "rcm/train/ceiling.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>

#include "rcm/model/extractor.h"
#include "rcm/train/data_loader.h"
#include "rcm/train/forward.h"
#include "rcm/train/homography_pairs.h"
#include "rcm/train/supervision.h"
#include "rcm/util/check.h"

namespace rcm {

namespace F = torch::nn::functional;

std::string CeilingKeypointsName(CeilingKeypoints k) {
  switch (k) {
    case CeilingKeypoints::kCorners:
      return "corners";
    case CeilingKeypoints::kGrid:
      return "grid";
    case CeilingKeypoints::kModel:
      return "model";
  }
  return "?";
}

CeilingKeypoints ParseCeilingKeypoints(const std::string& name) {
  if (name == "corners") return CeilingKeypoints::kCorners;
  if (name == "grid") return CeilingKeypoints::kGrid;
  if (name == "model") return CeilingKeypoints::kModel;
  RCM_THROW("keypoints takes corners, grid or model, got '", name, "'");
}

std::string CeilingSwitchName(CeilingSwitch s) {
  switch (s) {
    case kSwitcherOn:
      return "on";
    case kSwitcherOff:
      return "off";
    case kSwitcherFlipped:
      return "flipped";
  }
  return "?";
}

void CeilingOptions::Check() const {
  RCM_CHECK(num_pairs > 0, "num_pairs must be positive, got ", num_pairs);
  RCM_CHECK(coarse_stride > 0, "coarse_stride must be positive, got ", coarse_stride);
  RCM_CHECK(max_keypoints > 0, "max_keypoints must be positive, got ", max_keypoints);
  RCM_CHECK(pad_keypoints_to >= 0, "pad_keypoints_to must be >= 0, got ", pad_keypoints_to);
  RCM_CHECK(grid_step > 0, "grid_step must be positive, got ", grid_step);
  corners.Check();
  inference.Check();
  double last = 1.0;
  for (const double e : scale_bin_edges) {
    RCM_CHECK(std::isfinite(e) && e > last, "scale_bin_edges must be ascending and > 1, got ", e,
              " after ", last);
    last = e;
  }
}

void ModelCeilingOptions::Check() const {
  RCM_CHECK(num_pairs > 0, "num_pairs must be positive, got ", num_pairs);
  RCM_CHECK(precision_px > 0, "precision_px must be positive, got ", precision_px);
  inference.Check();
}

void CeilingTotals::Add(const CeilingPair& p) {
  ++pairs;
  for (int r = 0; r < 2; ++r) {
    for (int v = 0; v < 2; ++v) matches[r][v] += p.matches[r][v];
  }
}

double CeilingTotals::Mean(CeilingRule rule, CeilingView view) const {
  return pairs > 0 ? static_cast<double>(matches[rule][view]) / pairs : 0.0;
}

double CeilingTotals::Ratio(CeilingRule rule, CeilingView view, CeilingRule rule0,
                            CeilingView view0) const {
  const int64_t d = matches[rule0][view0];
  return d > 0 ? static_cast<double>(matches[rule][view]) / d : 0.0;
}

std::string CeilingTotals::Label() const {
  char s[64];
  if (max_zoom <= 0 && min_zoom <= 1) return "all";
  if (max_zoom <= 0) {
    std::snprintf(s, sizeof(s), "≥%g×", min_zoom);
  } else if (min_zoom <= 1) {
    std::snprintf(s, sizeof(s), "<%g×", max_zoom);
  } else {
    std::snprintf(s, sizeof(s), "%g–%g×", min_zoom, max_zoom);
  }
  return s;
}

namespace {

// MixSeed stream of the switch-label sampling (the pairs themselves use the
// trainer's validation stream, so that pair k < size() is the trainer's
// validation pair k for the same seed and split).
constexpr uint64_t kSeedStreamCeilingLabels = 0xCE111u;

at::Generator MakeGenerator(uint64_t seed, int64_t k, uint64_t stream) {
  return at::make_generator<at::CPUGeneratorImpl>(MixSeed(seed, static_cast<uint64_t>(k), stream));
}

// Pair k of the run, with its drawn scale when the source knows it.
struct DrawnPair {
  TrainingPair pair;
  std::optional<double> scale;
};

DrawnPair Draw(const PairSource& source, uint64_t seed, int64_t k) {
  at::Generator gen = MakeGenerator(seed, k, kSeedStreamValidation);
  const int64_t index = k % source.size();
  DrawnPair d;
  if (const auto* h = dynamic_cast<const HomographyPairSource*>(&source)) {
    GeneratedHomographyPair hp = h->Generate(index, gen);
    d.pair = std::move(hp.pair);
    d.scale = hp.info.scale;
  } else {
    d.pair = source.Get(index, gen);
  }
  return d;
}

int64_t RoundUp(int64_t v, int64_t m) { return (v + m - 1) / m * m; }

// [1, H, W] → [1, 1, H', W'] zero-padded to multiples of m.
torch::Tensor PadTo(const torch::Tensor& image, int64_t m) {
  const int64_t h = image.size(1), w = image.size(2);
  return F::pad(image.unsqueeze(0),
                F::PadFuncOptions({0, RoundUp(w, m) - w, 0, RoundUp(h, m) - h}));
}

// The strongest `max_keypoints` of (xy [N, 2] float, score [N]).
torch::Tensor TopK(const torch::Tensor& xy, const torch::Tensor& score, int64_t max_keypoints) {
  if (xy.size(0) <= max_keypoints) {
    const auto order = std::get<1>(score.sort(0, /*descending=*/true));
    return xy.index({order});
  }
  return xy.index({std::get<1>(torch::topk(score, max_keypoints))});
}

// Corners as the detector's labels define them: at most one per cell.
torch::Tensor CornerKeypoints(const torch::Tensor& image, const CeilingOptions& o) {
  const int64_t cell = o.corners.cell;
  const int64_t h = image.size(1), w = image.size(2);
  const auto padded = PadTo(image, cell);
  const auto labels = CornerLabels(padded, o.corners, {{h, w}})[0];  // [H/c, W/c]
  const auto idx = torch::nonzero(labels < cell * cell);             // [K, 2] (cy, cx)
  const auto cls = labels.index({idx.select(1, 0), idx.select(1, 1)});
  const auto y = idx.select(1, 0) * cell + torch::div(cls, cell, "floor");
  const auto x = idx.select(1, 1) * cell + torch::remainder(cls, cell);
  const auto response = CornerResponse(padded, o.corners)[0].index({y, x});
  return TopK(torch::stack({x, y}, 1).to(torch::kFloat), response, o.max_keypoints);
}

torch::Tensor GridKeypoints(const torch::Tensor& image, const CeilingOptions& o) {
  const int64_t h = image.size(1), w = image.size(2);
  const int64_t border = o.inference.remove_borders, step = o.grid_step;
  std::vector<float> xy;
  for (int64_t y = step / 2; y < h; y += step) {
    for (int64_t x = step / 2; x < w; x += step) {
      if (x < border || y < border || x >= w - border || y >= h - border) continue;
      xy.push_back(static_cast<float>(x));
      xy.push_back(static_cast<float>(y));
    }
  }
  return torch::tensor(xy, torch::kFloat).view({-1, 2});
}

torch::Tensor ModelKeypoints(RcmModelImpl& model, const torch::Tensor& image,
                             const CeilingOptions& o) {
  const auto device = model.dustbin.device();
  const auto padded = PadTo(image, model.config.size_multiple()).to(device);
  const auto f = model.extractor->Forward(padded, o.inference.nms_radius);
  InferenceOptions inference = o.inference;
  inference.max_keypoints = o.max_keypoints;
  const Keypoints kp =
      SelectKeypoints(f.scores.select(0, 0), image.size(1), image.size(2), inference);
  return kp.xy.to(torch::kCPU, torch::kFloat);
}

torch::Tensor DetectKeypoints(const torch::Tensor& image, const CeilingOptions& o,
                              RcmModelImpl* model) {
  RCM_CHECK(image.defined() && image.dim() == 3 && image.size(0) == 1,
            "images must be [1, H, W], got ", image.defined() ? image.sizes() : c10::IntArrayRef{});
  switch (o.keypoints) {
    case CeilingKeypoints::kCorners:
      return CornerKeypoints(image.to(torch::kCPU, torch::kFloat), o);
    case CeilingKeypoints::kGrid:
      return GridKeypoints(image, o);
    case CeilingKeypoints::kModel:
      return ModelKeypoints(*model, image.to(torch::kFloat), o);
  }
  RCM_THROW("unknown keypoint source");
}

}  // namespace

PairMatchCounts CountPairMatches(const PairGeometry& geometry, const torch::Tensor& keypoints0,
                                 const torch::Tensor& keypoints1, ImageSize image0_size,
                                 ImageSize image1_size, int coarse_stride,
                                 at::Generator generator) {
  torch::NoGradGuard no_grad;
  RCM_CHECK(coarse_stride > 0, "coarse_stride must be positive, got ", coarse_stride);
  SupervisionOptions sup;
  sup.coarse_stride = coarse_stride;
  // The label's scale estimate unclamped (the clamp is the loss's business;
  // the label, s < 1, does not depend on it).
  sup.switch_scale_clamp = 1e9;
  const torch::Tensor* keypoints[2] = {&keypoints0, &keypoints1};
  const ImageSize sizes[2] = {image0_size, image1_size};
  PairMatchCounts out;
  for (int from = 0; from < 2; ++from) {
    const torch::Tensor& kp = *keypoints[from];
    RCM_CHECK(kp.defined() && kp.dim() == 2 && kp.size(1) == 2, "keypoints", from,
              " must be [N, 2] (x, y), got ", kp.defined() ? kp.sizes() : c10::IntArrayRef{});
    if (kp.size(0) == 0) continue;
    const ImageSize target = sizes[1 - from];
    const ImageSize target_size{RoundUp(target.height, coarse_stride),
                                RoundUp(target.width, coarse_stride)};
    const PairTargets t =
        SupervisePair(geometry, /*switched=*/from == 1, kp, target_size, sup, generator);
    out.many_to_one[from] = t.coarse.i_ids.size(0);
    out.one_to_one[from] =
        t.coarse.j_ids.numel() > 0 ? std::get<0>(torch::_unique(t.coarse.j_ids)).size(0) : 0;
    // The label from the direction with more GT pairs (the steadier estimate).
    if (t.switch_.valid &&
        (!out.switch_label.valid || t.switch_.num_pairs > out.switch_label.num_pairs)) {
      out.switch_label = t.switch_;
    }
  }
  return out;
}

CeilingCounts CountGroundTruthMatches(const PairSource& source, const CeilingOptions& options,
                                      RcmModelImpl* model) {
  options.Check();
  RCM_CHECK(source.size() > 0, "the pair source is empty: ", source.Describe());
  RCM_CHECK(options.keypoints != CeilingKeypoints::kModel || model != nullptr,
            "keypoints = model needs a model");
  torch::NoGradGuard no_grad;
  if (model != nullptr) model->eval();

  CeilingCounts out;
  out.all.max_zoom = 0;
  double lo = 1.0;
  for (const double e : options.scale_bin_edges) {
    CeilingTotals b;
    b.min_zoom = lo;
    b.max_zoom = e;
    out.bins.push_back(b);
    lo = e;
  }
  CeilingTotals last;
  last.min_zoom = lo;
  last.max_zoom = 0;
  out.bins.push_back(last);

  for (int64_t k = 0; k < options.num_pairs; ++k) {
    const DrawnPair d = Draw(source, options.seed, k);
    const TrainingPair& tp = d.pair;
    at::Generator gen = MakeGenerator(options.seed, k, kSeedStreamCeilingLabels);
    CeilingPair p;
    p.name = tp.name;
    torch::Tensor kp[2] = {
        PadPoints(DetectKeypoints(tp.image0, options, model), options.pad_keypoints_to,
                  {tp.image0.size(1), tp.image0.size(2)}, options.inference.remove_borders, gen),
        PadPoints(DetectKeypoints(tp.image1, options, model), options.pad_keypoints_to,
                  {tp.image1.size(1), tp.image1.size(2)}, options.inference.remove_borders, gen)};
    for (int i = 0; i < 2; ++i) {
      p.keypoints[i] = kp[i].size(0);
      out.keypoints += kp[i].size(0);
    }
    const ImageSize size0{tp.image0.size(1), tp.image0.size(2)};
    const ImageSize size1{tp.image1.size(1), tp.image1.size(2)};
    const PairMatchCounts c =
        CountPairMatches(tp.geometry, kp[0], kp[1], size0, size1, options.coarse_stride, gen);
    const SwitchTargets& label = c.switch_label;
    if (label.valid) {
      p.switch_label = label.switch_;
      ++out.switch_label_valid;
    }
    if (d.scale) {
      p.scale = *d.scale;
      p.scale_known = true;
      if (label.valid && label.switch_ == (p.scale > 1)) ++out.switch_label_agrees;
    } else if (label.valid) {
      p.scale = 1.0 / label.scale;  // label.scale = d_A / d_B; s > 1: image 1 larger
      ++out.switch_label_agrees;
    }
    p.switched = p.scale > 1;
    const int larger = p.switched ? 1 : 0;
    p.matches[kManyToOne][kSourceImage0] = c.many_to_one[0];
    p.matches[kOneToOne][kSourceImage0] = c.one_to_one[0];
    p.matches[kManyToOne][kSourceLargerScale] = c.many_to_one[larger];
    p.matches[kOneToOne][kSourceLargerScale] = c.one_to_one[larger];
    out.all.Add(p);
    for (auto& b : out.bins) {
      if (p.zoom() >= b.min_zoom && (b.max_zoom <= 0 || p.zoom() < b.max_zoom)) {
        b.Add(p);
        break;
      }
    }
    out.pairs.push_back(std::move(p));
  }
  return out;
}

ModelCeiling EvaluateModelCeiling(RcmModelImpl& model, const PairSource& source,
                                  const ModelCeilingOptions& options) {
  options.Check();
  RCM_CHECK(source.size() > 0, "the pair source is empty: ", source.Describe());
  torch::NoGradGuard no_grad;
  model.eval();
  const auto device = model.dustbin.device();
  TrainingForwardOptions fwd;
  fwd.inference = options.inference;
  SupervisionOptions sup = SupervisionOptions::For(model.config);
  ModelCeiling out;
  for (int64_t k = 0; k < options.num_pairs; ++k) {
    const DrawnPair d = Draw(source, options.seed, k);
    // The pair twice: pass 0 forced unswitched, pass 1 forced switched.
    Batch batch = CollatePairs({d.pair, d.pair}, model.config.size_multiple());
    if (!device.is_cpu()) batch = batch.To(device);
    at::Generator gen = MakeGenerator(options.seed, k, kSeedStreamCeilingLabels);
    const auto passes = ForwardCoarse(model, batch.images0, batch.images1, fwd, gen, {false, true},
                                      batch.valid0, batch.valid1);
    const bool decision = passes[0].switch_probs[0].item<float>() > 0.5f;
    const PairGeometry& geometry = batch.geometry[0];

    ModelSettingStats res[2][2];  // [pass = switched][rule]
    for (int s = 0; s < 2; ++s) {
      const CoarsePass& pass = passes[s];
      const int64_t m = pass.i_ids.size(0);
      if (m == 0) continue;
      const auto fine = ForwardFine(model, pass, pass.i_ids, pass.j_ids);
      const CheckedMatches cm = CheckMatches(model.config, pass, fine, geometry, options.precision_px);
      const auto& ok = cm.correct;
      const auto& counted = cm.counted;
      const auto& P = pass.assignments.back();
      const int64_t hw = P.size(1) - 1;
      const auto column_best = std::get<1>(P.narrow(1, 0, hw).max(0));  // [HW]
      const auto mutual = column_best.index({pass.j_ids}) == pass.i_ids;
      res[s][kManyToOne].matches = counted.sum().item<int64_t>();
      res[s][kManyToOne].correct = ok.sum().item<int64_t>();
      res[s][kOneToOne].matches = (counted & mutual).sum().item<int64_t>();
      res[s][kOneToOne].correct = (ok & mutual).sum().item<int64_t>();
    }
    const int on = decision ? 1 : 0;
    const int index_of[3] = {on, 0, 1 - on};  // on, off, flipped
    for (int mode = 0; mode < 3; ++mode) {
      for (int r = 0; r < 2; ++r) {
        out.stats[mode][r].matches += res[index_of[mode]][r].matches;
        out.stats[mode][r].correct += res[index_of[mode]][r].correct;
      }
    }
    ++out.pairs;
    out.switched += decision ? 1 : 0;
    std::optional<bool> truth;
    if (d.scale) {
      truth = *d.scale > 1;
    } else {
      const auto& pass = passes[0];
      if (pass.keypoints0.size(0) > 0) {
        const PairTargets t =
            SupervisePair(geometry, false, pass.keypoints0, pass.target_size, sup, gen);
        if (t.switch_.valid) truth = t.switch_.switch_;
      }
    }
    if (truth) {
      ++out.switch_known;
      out.switch_right += (*truth == decision) ? 1 : 0;
      const double zoom = d.scale ? std::max(*d.scale, 1.0 / *d.scale) : 0.0;
      if (zoom >= 2.0 && zoom <= 6.0) {
        ++out.switch_known_2to6;
        out.switch_right_2to6 += (*truth == decision) ? 1 : 0;
      }
    }
  }
  return out;
}

}  // namespace rcm
