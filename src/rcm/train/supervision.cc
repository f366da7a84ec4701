#include "rcm/train/supervision.h"

#include <algorithm>
#include <cmath>

#include "rcm/util/check.h"

namespace rcm {

using torch::indexing::Slice;

namespace {

void CheckPoints(const torch::Tensor& points, const char* name) {
  RCM_CHECK(points.defined() && points.dim() == 2 && points.size(1) == 2, name,
            " must be [N, 2] (x, y), got ",
            points.defined() ? points.sizes() : torch::IntArrayRef{});
  RCM_CHECK(points.is_floating_point(), name, " must be floating point");
}

void CheckShape(const torch::Tensor& t, torch::IntArrayRef shape, const char* name) {
  RCM_CHECK(t.defined(), name, " is undefined");
  RCM_CHECK(t.sizes() == shape, name, " must be ", shape, ", got ", t.sizes());
}

// 0 < x < W−1 and 0 < y < H−1 (the reference's covisibility test).
torch::Tensor Inside(const torch::Tensor& p, int64_t height, int64_t width) {
  const auto x = p.select(1, 0), y = p.select(1, 1);
  return (x > 0) & (x < width - 1) & (y > 0) & (y < height - 1);
}

// Indices (on CPU) of a uniformly random subset of size k of [0, n), ascending.
torch::Tensor RandomSubset(int64_t n, int64_t k, at::Generator generator) {
  auto perm = torch::randperm(n, generator, torch::kLong);
  return std::get<0>(perm.narrow(0, 0, k).sort());
}

}  // namespace

void DepthWarpOptions::Check() const {
  RCM_CHECK(max_relative_depth_error > 0, "max_relative_depth_error must be positive, got ",
            max_relative_depth_error);
  RCM_CHECK(projection_epsilon >= 0, "projection_epsilon must be >= 0, got ", projection_epsilon);
}

Warp WarpByHomography(const torch::Tensor& points, const torch::Tensor& H, ImageSize target) {
  torch::NoGradGuard no_grad;
  CheckPoints(points, "points");
  CheckShape(H, {3, 3}, "homography");
  RCM_CHECK(target.height > 0 && target.width > 0, "target size must be positive");
  // In double: the homography may be far from the identity.
  const auto p = points.to(torch::kDouble);
  const auto Hd = H.to(p.device(), torch::kDouble);
  const auto ph = torch::cat({p, torch::ones({p.size(0), 1}, p.options())}, 1);
  const auto q = torch::matmul(ph, Hd.t());
  const auto w = q.select(1, 2);
  const auto positive = w > 0;
  const auto safe_w = torch::where(positive, w, torch::ones_like(w));
  Warp out;
  out.points = (q.narrow(1, 0, 2) / safe_w.unsqueeze(1)).to(points.scalar_type());
  out.valid = positive & Inside(out.points, target.height, target.width);
  return out;
}

Warp WarpByDepth(const torch::Tensor& points, const torch::Tensor& depth_source,
                 const torch::Tensor& depth_target, const torch::Tensor& K_source,
                 const torch::Tensor& K_target, const torch::Tensor& T_source_to_target,
                 const DepthWarpOptions& options) {
  torch::NoGradGuard no_grad;
  options.Check();
  CheckPoints(points, "points");
  RCM_CHECK(depth_source.defined() && depth_source.dim() == 2, "source depth must be [H, W]");
  RCM_CHECK(depth_target.defined() && depth_target.dim() == 2, "target depth must be [H, W]");
  CheckShape(K_source, {3, 3}, "K_source");
  CheckShape(K_target, {3, 3}, "K_target");
  CheckShape(T_source_to_target, {4, 4}, "T_source_to_target");
  const int64_t hs = depth_source.size(0), ws = depth_source.size(1);
  const int64_t ht = depth_target.size(0), wt = depth_target.size(1);
  const auto opts = points.options();
  const int64_t n = points.size(0);

  // Depth at the rounded point (0, i.e. invalid, outside the map).
  const auto rounded = torch::round(points).to(torch::kLong);
  const auto rx = rounded.select(1, 0), ry = rounded.select(1, 1);
  const auto in_source = (rx >= 0) & (rx < ws) & (ry >= 0) & (ry < hs);
  const auto z0 = torch::where(
      in_source,
      depth_source.to(opts).index({ry.clamp(0, hs - 1), rx.clamp(0, ws - 1)}),
      torch::zeros({n}, opts));
  const auto has_depth = z0 > 0;

  // Unproject, move, project (the reference's order of operations, in float).
  const auto ph = torch::cat({points, torch::ones({n, 1}, opts)}, 1) * z0.unsqueeze(1);
  const auto cam0 = torch::matmul(torch::inverse(K_source.to(opts)), ph.t());  // [3, N]
  const auto T = T_source_to_target.to(opts);
  const auto cam1 =
      torch::matmul(T.index({Slice(0, 3), Slice(0, 3)}), cam0) + T.index({Slice(0, 3), Slice(3, 4)});
  const auto proj = torch::matmul(K_target.to(opts), cam1).t();  // [N, 3]
  const auto z1 = proj.select(1, 2);
  Warp out;
  out.points = proj.narrow(1, 0, 2) / (z1.unsqueeze(1) + options.projection_epsilon);

  const auto covisible = Inside(out.points, ht, wt);
  // Depth of the target at the truncated warped pixel.
  const auto tx = out.points.select(1, 0).to(torch::kLong).clamp(0, wt - 1);
  const auto ty = out.points.select(1, 1).to(torch::kLong).clamp(0, ht - 1);
  const auto d1 = depth_target.to(opts).index({ty, tx});
  const auto consistent = ((z1 - d1) / z1).abs() < options.max_relative_depth_error;
  out.valid = has_depth & covisible & consistent;
  if (options.missing_depth_unknown) out.unknown = ~has_depth | (covisible & ~(d1 > 0));
  return out;
}

PairGeometry PairGeometry::FromHomography(const torch::Tensor& H_0to1, ImageSize size0,
                                          ImageSize size1) {
  PairGeometry g;
  g.H_0to1 = H_0to1;
  g.size0 = size0;
  g.size1 = size1;
  g.Check();
  return g;
}

PairGeometry PairGeometry::FromDepth(const torch::Tensor& depth0, const torch::Tensor& depth1,
                                     const torch::Tensor& K0, const torch::Tensor& K1,
                                     const torch::Tensor& T_0to1, const torch::Tensor& T_1to0) {
  PairGeometry g;
  RCM_CHECK(depth0.defined() && depth0.dim() == 2 && depth1.defined() && depth1.dim() == 2,
            "depth maps must be [H, W]");
  g.depth0 = depth0;
  g.depth1 = depth1;
  g.K0 = K0;
  g.K1 = K1;
  g.T_0to1 = T_0to1;
  g.T_1to0 = T_1to0;
  g.size0 = {depth0.size(0), depth0.size(1)};
  g.size1 = {depth1.size(0), depth1.size(1)};
  g.Check();
  return g;
}

void PairGeometry::Check() const {
  RCM_CHECK(size0.height > 0 && size0.width > 0 && size1.height > 0 && size1.width > 0,
            "image sizes must be positive, got ", size0.height, "x", size0.width, " and ",
            size1.height, "x", size1.width);
  RCM_CHECK(has_homography() || has_depth(), "a pair needs a homography or depth + pose");
  if (has_homography()) CheckShape(H_0to1, {3, 3}, "H_0to1");
  if (has_depth()) {
    RCM_CHECK(depth1.defined(), "depth1 is undefined");
    CheckShape(depth0, {size0.height, size0.width}, "depth0");
    CheckShape(depth1, {size1.height, size1.width}, "depth1");
    CheckShape(K0, {3, 3}, "K0");
    CheckShape(K1, {3, 3}, "K1");
    CheckShape(T_0to1, {4, 4}, "T_0to1");
    if (T_1to0.defined()) CheckShape(T_1to0, {4, 4}, "T_1to0");
  }
}

Warp WarpPoints(const PairGeometry& geometry, const torch::Tensor& points, int from,
                const DepthWarpOptions& depth_options) {
  torch::NoGradGuard no_grad;
  RCM_CHECK(from == 0 || from == 1, "`from` must be 0 or 1, got ", from);
  geometry.Check();
  if (geometry.has_depth()) {
    DepthWarpOptions o = depth_options;
    o.missing_depth_unknown = o.missing_depth_unknown || geometry.sparse_depth;
    if (from == 0) {
      return WarpByDepth(points, geometry.depth0, geometry.depth1, geometry.K0, geometry.K1,
                         geometry.T_0to1, o);
    }
    const auto T_1to0 = geometry.T_1to0.defined()
                            ? geometry.T_1to0
                            : torch::inverse(geometry.T_0to1.to(torch::kDouble))
                                  .to(geometry.T_0to1.scalar_type());
    return WarpByDepth(points, geometry.depth1, geometry.depth0, geometry.K1, geometry.K0, T_1to0,
                       o);
  }
  if (from == 0) return WarpByHomography(points, geometry.H_0to1, geometry.size1);
  return WarpByHomography(points, torch::inverse(geometry.H_0to1.to(torch::kDouble)),
                          geometry.size0);
}

SupervisionOptions SupervisionOptions::For(const ModelConfig& config) {
  SupervisionOptions o;
  o.coarse_stride = config.coarse_stride();
  o.fine_window = config.fine_window();
  return o;
}

void SupervisionOptions::Check() const {
  RCM_CHECK(coarse_stride > 0, "coarse_stride must be positive, got ", coarse_stride);
  RCM_CHECK(fine_window > 0 && fine_window % 2 == 1, "fine_window must be odd and positive, got ",
            fine_window);
  depth.Check();
  RCM_CHECK(switch_max_reprojection_error > 0, "switch_max_reprojection_error must be positive");
  RCM_CHECK(switch_max_pairs >= 2, "switch_max_pairs must be >= 2, got ", switch_max_pairs);
  RCM_CHECK(switch_scale_clamp >= 1, "switch_scale_clamp must be >= 1, got ",
            switch_scale_clamp);
}

TargetGrid TargetGrid::For(ImageSize image, int64_t stride, ImageSize valid) {
  RCM_CHECK(stride > 0, "grid stride must be positive");
  RCM_CHECK(image.height % stride == 0 && image.width % stride == 0, "target size ",
            image.height, "x", image.width, " is not a multiple of the stride ", stride);
  TargetGrid g;
  g.stride = stride;
  g.rows = image.height / stride;
  g.cols = image.width / stride;
  g.bounds = valid.height > 0 ? valid : image;
  return g;
}

torch::Tensor TargetGrid::Points(const torch::TensorOptions& options) const {
  const auto j = torch::arange(rows * cols, options.dtype(torch::kLong));
  return torch::stack({torch::remainder(j, cols), torch::div(j, cols, "floor")}, 1)
      .mul(stride)
      .to(options);
}

CoarseTargets ComputeCoarseTargets(const Warp& warp, const TargetGrid& grid,
                                   const SupervisionOptions& options) {
  torch::NoGradGuard no_grad;
  options.Check();
  CheckPoints(warp.points, "warped points");
  RCM_CHECK(warp.valid.defined() && warp.valid.sizes() == torch::IntArrayRef{warp.points.size(0)},
            "warp.valid must be [N]");
  RCM_CHECK(grid.rows > 0 && grid.cols > 0, "empty target grid");
  const double c = static_cast<double>(grid.stride);
  const auto& p = warp.points;
  const auto g = torch::round(p / c).to(torch::kLong);  // nearest grid point
  const auto gx = g.select(1, 0), gy = g.select(1, 1);
  const auto on_grid = (gx >= 0) & (gx < grid.cols) & (gy >= 0) & (gy < grid.rows);
  const auto dist = (p - g.to(p.scalar_type()) * c).norm(2, 1);
  const auto near = dist <= c / 2 * std::sqrt(2.0) + 1e-6;
  auto ok = warp.valid.to(torch::kBool) & on_grid & near;
  if (options.reference_square_bounds) {
    const int64_t side = std::min(grid.bounds.height, grid.bounds.width);
    ok = ok & (p.select(1, 0) < side - 1) & (p.select(1, 1) < side - 1);
  }
  CoarseTargets t;
  t.warped = p;
  auto unmatched = torch::full_like(gx, -1);
  if (warp.unknown.defined()) {
    unmatched = torch::where(warp.unknown.to(torch::kBool), torch::full_like(gx, kIgnoreLabel),
                             unmatched);
  }
  t.labels = torch::where(ok, gy * grid.cols + gx, unmatched);
  t.i_ids = torch::nonzero(ok).select(1, 0);
  t.j_ids = t.labels.index({t.i_ids});
  return t;
}

torch::Tensor ComputeFineTargets(const torch::Tensor& warped, const torch::Tensor& i_ids,
                                 const torch::Tensor& j_ids, const TargetGrid& grid,
                                 const SupervisionOptions& options) {
  torch::NoGradGuard no_grad;
  CheckPoints(warped, "warped points");
  RCM_CHECK(i_ids.dim() == 1 && j_ids.dim() == 1 && i_ids.size(0) == j_ids.size(0),
            "i_ids and j_ids must be [M] each, got ", i_ids.sizes(), " and ", j_ids.sizes());
  const auto grid_points = grid.Points(warped.options()).index({j_ids.to(warped.device())});
  const double half = options.fine_window / 2;  // w/2, integer division
  return (warped.index({i_ids.to(warped.device())}) - grid_points) / 2 / half;
}

SwitchTargets ComputeSwitchTargets(const PairGeometry& geometry, bool switched,
                                   const torch::Tensor& keypoints, const CoarseTargets& coarse,
                                   const TargetGrid& grid, const SupervisionOptions& options,
                                   at::Generator generator) {
  torch::NoGradGuard no_grad;
  options.Check();
  CheckPoints(keypoints, "keypoints");
  const auto fopts = keypoints.options();
  SwitchTargets s;
  s.spv_scale = torch::tensor({0.0f, 1.0f}, fopts);
  const double thr = options.switch_max_reprojection_error;

  const auto i_gt = coarse.i_ids.to(keypoints.device());
  const auto j_gt = coarse.j_ids.to(keypoints.device());
  if (i_gt.size(0) >= 2) {
    // Forward error: the warped source point to its GT grid point.
    const auto grid_pts = grid.Points(fopts);
    const auto forward_err =
        (coarse.warped.to(fopts).index({i_gt}) - grid_pts.index({j_gt})).norm(2, 1);
    // Back-warp of the GT grid points (each once) into the source.
    const auto uniq = std::get<0>(torch::_unique(j_gt, /*sorted=*/true));
    const Warp back = WarpPoints(geometry, grid_pts.index({uniq}), switched ? 0 : 1, options.depth);
    // For each such grid point, the nearest source keypoint to its back-warp.
    const auto d = torch::cdist(back.points.unsqueeze(0), keypoints.unsqueeze(0)).squeeze(0);
    const auto nearest = std::get<1>(d.min(1));  // [U]
    // Map each GT pair to the row of its grid point in `uniq`.
    auto row_of = torch::full({grid.rows * grid.cols}, -1, fopts.dtype(torch::kLong));
    row_of.index_put_({uniq}, torch::arange(uniq.size(0), row_of.options()));
    const auto rows = row_of.index({j_gt});
    const auto back_err = (back.points.index({rows}) - keypoints.index({i_gt})).norm(2, 1);
    const auto keep = back.valid.index({rows}) & (nearest.index({rows}) == i_gt) &
                      (forward_err < thr) & (back_err < thr);
    auto pairs = torch::nonzero(keep).select(1, 0);
    s.num_pairs = pairs.size(0);
    if (s.num_pairs > options.switch_max_pairs) {
      pairs = pairs.index({RandomSubset(s.num_pairs, options.switch_max_pairs, generator)
                               .to(pairs.device())});
    }
    if (pairs.size(0) >= 2) {
      const auto src = keypoints.index({i_gt.index({pairs})}).to(torch::kDouble);
      const auto tgt = grid_pts.index({j_gt.index({pairs})}).to(torch::kDouble);
      // Mean pairwise distance (diagonal included: the same factor on both sides).
      const double d_src = torch::cdist(src.unsqueeze(0), src.unsqueeze(0)).mean().item<double>();
      const double d_tgt = torch::cdist(tgt.unsqueeze(0), tgt.unsqueeze(0)).mean().item<double>();
      const double d_a = switched ? d_tgt : d_src;  // image 0
      const double d_b = switched ? d_src : d_tgt;  // image 1
      if (d_a > 0 && d_b > 0) {
        s.valid = true;
        s.scale = std::clamp(d_a / d_b, 1.0 / options.switch_scale_clamp,
                             options.switch_scale_clamp);
        s.switch_ = s.scale < 1;
        if (s.switch_) s.spv_scale = torch::tensor({1.0f, 0.0f}, fopts);
      }
    }
  }
  return s;
}

PairTargets SupervisePair(const PairGeometry& geometry, bool switched,
                          const torch::Tensor& keypoints, ImageSize target_image,
                          const SupervisionOptions& options, at::Generator generator) {
  torch::NoGradGuard no_grad;
  options.Check();
  geometry.Check();
  const ImageSize bounds = switched ? geometry.size0 : geometry.size1;
  PairTargets t;
  t.grid = TargetGrid::For(target_image, options.coarse_stride, bounds);
  const Warp warp = WarpPoints(geometry, keypoints, switched ? 1 : 0, options.depth);
  t.coarse = ComputeCoarseTargets(warp, t.grid, options);
  t.switch_ =
      ComputeSwitchTargets(geometry, switched, keypoints, t.coarse, t.grid, options, generator);
  return t;
}

void FineSamplingOptions::Check() const {
  RCM_CHECK(max_ratio > 0 && max_ratio <= 1, "max_ratio must be in (0, 1], got ", max_ratio);
  RCM_CHECK(min_gt_pad >= 0, "min_gt_pad must be >= 0, got ", min_gt_pad);
}

FineSamples SampleFineMatches(const torch::Tensor& pred_i_ids, const torch::Tensor& pred_j_ids,
                              const torch::Tensor& gt_i_ids, const torch::Tensor& gt_j_ids,
                              const FineSamplingOptions& options, at::Generator generator) {
  torch::NoGradGuard no_grad;
  options.Check();
  RCM_CHECK(pred_i_ids.dim() == 1 && pred_i_ids.sizes() == pred_j_ids.sizes(),
            "predicted i_ids and j_ids must be [P] each");
  RCM_CHECK(gt_i_ids.dim() == 1 && gt_i_ids.sizes() == gt_j_ids.sizes(),
            "GT i_ids and j_ids must be [G] each");
  const auto device = pred_i_ids.device();
  const int64_t num_pred = pred_i_ids.size(0), num_gt = gt_i_ids.size(0);
  FineSamples out;
  if (num_gt == 0) {
    out.i_ids = pred_i_ids;
    out.j_ids = pred_j_ids;
    out.num_predicted = num_pred;
    return out;
  }
  const auto budget = static_cast<int64_t>(std::floor(options.max_ratio * num_gt));
  const int64_t max_pred = std::max<int64_t>(budget - options.min_gt_pad, 0);
  torch::Tensor keep_i = pred_i_ids, keep_j = pred_j_ids;
  if (num_pred > max_pred) {
    const auto idx = RandomSubset(num_pred, max_pred, generator).to(device);
    keep_i = pred_i_ids.index({idx});
    keep_j = pred_j_ids.index({idx});
  }
  out.num_predicted = keep_i.size(0);
  out.num_padded = std::max<int64_t>(budget - out.num_predicted, options.min_gt_pad);
  const auto pad = torch::randint(num_gt, {out.num_padded}, generator, torch::kLong)
                       .to(gt_i_ids.device());
  out.i_ids = torch::cat({keep_i, gt_i_ids.index({pad}).to(device)});
  out.j_ids = torch::cat({keep_j, gt_j_ids.index({pad}).to(device)});
  return out;
}

}  // namespace rcm
