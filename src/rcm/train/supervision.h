// Training targets (rcm-spec.md §9, paper §3.5): where the source keypoints of
// a pair land in the target image (by a homography or by depth + pose), the
// many-to-one coarse ground truth with dustbin labels, the fine targets of
// given coarse matches, the switch label, and the training-time sampling of
// the matches the fine stage sees.
//
// Frames: "source" is the sparse image after the view switch (image 1 of the
// caller when the pair is switched), "target" the dense one. A PairGeometry
// is always given in the caller's frame (image 0 → image 1); the functions
// here pick the direction from `switched`.
//
// Everything here runs under torch::NoGradGuard and returns tensors without
// gradient, on the device of the inputs.
#pragma once

#include <cstdint>

#include <torch/torch.h>

#include "rcm/model/config.h"
#include "rcm/model/rcm_model.h"

namespace rcm {

// Source points warped into the target image.
struct Warp {
  torch::Tensor points;  // [N, 2] float (x, y) in target pixels (also where `valid` is false)
  torch::Tensor valid;   // [N] bool: lands inside the target (0 < x < W−1, 0 < y < H−1)
                         // and, for depth warps, has valid and consistent depth
  // [N] bool, or undefined: points whose fate the depth cannot tell (no depth
  // at the source point, or none where it lands inside the target). Set only
  // by depth warps with DepthWarpOptions::missing_depth_unknown.
  torch::Tensor unknown;
};

// Warps points [N, 2] (x, y) by the homography H [3, 3] (source pixels →
// target pixels) into a target of size `target`. A point whose projective
// denominator is not positive (behind the plane's horizon) is invalid.
Warp WarpByHomography(const torch::Tensor& points, const torch::Tensor& H, ImageSize target);

struct DepthWarpOptions {
  // A warp is consistent when |depth_target − z| / z < this, z the computed depth.
  double max_relative_depth_error = 0.2;
  // Added to z before the perspective division (the reference's guard).
  double projection_epsilon = 1e-4;
  // Sparse depth (a reconstruction's points, rcm/reconstruction): a missing
  // depth says nothing about a point, so such points are `unknown` (the
  // coarse GT gives them kIgnoreLabel and the loss leaves them out) instead
  // of invalid (the dustbin). The reference's dense MVS depth: false.
  bool missing_depth_unknown = false;

  void Check() const;
};

// The reference's depth warp: depth_source [H0, W0] sampled at the rounded
// point (0 = invalid), unprojected with K_source [3, 3], moved by
// T_source_to_target [4, 4], projected with K_target (dividing by z + 1e-4);
// covisible if 0 < x < W1−1 and 0 < y < H1−1 (depth_target [H1, W1]);
// consistent if depth_target at the truncated warped pixel agrees with z.
Warp WarpByDepth(const torch::Tensor& points, const torch::Tensor& depth_source,
                 const torch::Tensor& depth_target, const torch::Tensor& K_source,
                 const torch::Tensor& K_target, const torch::Tensor& T_source_to_target,
                 const DepthWarpOptions& options = {});

// The ground-truth geometry of a pair, in the caller's frame: either a
// homography or depth maps + intrinsics + relative pose.
struct PairGeometry {
  ImageSize size0, size1;  // the images' (valid) sizes; bounds of homography warps

  torch::Tensor H_0to1;  // [3, 3] image-0 pixels → image-1 pixels, or undefined

  torch::Tensor depth0, depth1;  // [H0, W0], [H1, W1] (0 = invalid), or undefined
  torch::Tensor K0, K1;          // [3, 3]
  torch::Tensor T_0to1;          // [4, 4]
  torch::Tensor T_1to0;          // [4, 4]; when undefined, the inverse of T_0to1
  // Depth known only at some pixels (a reconstruction's points): warps treat
  // missing depth as unknown (DepthWarpOptions::missing_depth_unknown).
  bool sparse_depth = false;

  static PairGeometry FromHomography(const torch::Tensor& H_0to1, ImageSize size0, ImageSize size1);
  // Sizes from the depth maps.
  static PairGeometry FromDepth(const torch::Tensor& depth0, const torch::Tensor& depth1,
                                const torch::Tensor& K0, const torch::Tensor& K1,
                                const torch::Tensor& T_0to1,
                                const torch::Tensor& T_1to0 = torch::Tensor());

  bool has_homography() const { return H_0to1.defined(); }
  bool has_depth() const { return depth0.defined(); }
  // Throws rcm::Error on a missing or wrongly shaped field.
  void Check() const;
};

// Warps points of image `from` (0 or 1) into the other image of the pair.
Warp WarpPoints(const PairGeometry& geometry, const torch::Tensor& points, int from,
                const DepthWarpOptions& depth_options = {});

struct SupervisionOptions {
  // c: stride of the target grid (8 for RCM, 16 for RCM-Lite).
  int coarse_stride = 8;
  // w: fine window side in stride-2 pixels (5 for RCM, 9 for RCM-Lite).
  int fine_window = 5;
  // Depth warp settings.
  DepthWarpOptions depth;
  // Switch GT: a GT pair counts when its reprojection error is below this
  // (pixels) both ways.
  double switch_max_reprojection_error = 5.0;
  // Switch GT: at most this many pairs are sampled for the distance ratio.
  int switch_max_pairs = 500;
  // Switch GT: the scale ratio d_A / d_B is clamped to [1/x, x].
  double switch_scale_clamp = 3.0;
  // Reproduces a quirk of the authors' coarse supervision (found from the
  // loss fixtures, not in the spec): their bounds test compares the warped x
  // with the target's height and y with its width, so for non-square targets
  // only the top-left min(H, W)² square yields coarse GT. Off by default (the
  // reference trains on 832×832 squares, where it makes no difference); the
  // parity test turns it on.
  bool reference_square_bounds = false;

  // Settings for a model variant (stride and window).
  static SupervisionOptions For(const ModelConfig& config);
  void Check() const;
};

// The dense grid of a target image [H, W] (padding included): grid point
// (X, Y) is pixel (c·X, c·Y), index j = Y·cols + X.
struct TargetGrid {
  int64_t stride = 8;
  int64_t rows = 0, cols = 0;
  ImageSize bounds;  // the target's valid size (for the reference_square_bounds quirk)

  static TargetGrid For(ImageSize image, int64_t stride, ImageSize valid = {});
  torch::Tensor Points(const torch::TensorOptions& options) const;  // [rows·cols, 2] (x, y)
};

// Coarse label of a source point that the ground truth cannot decide
// (sparse depth): neither a match nor the dustbin; the coarse loss skips it.
inline constexpr int64_t kIgnoreLabel = -2;

// Coarse ground truth of one pair's source points.
struct CoarseTargets {
  torch::Tensor labels;  // [N] int64: GT grid index of each source point, −1 = dustbin,
                         // kIgnoreLabel = unknown (Warp::unknown and no match)
  torch::Tensor i_ids;   // [G] source points with a GT match, ascending
  torch::Tensor j_ids;   // [G] their grid points (several i may share one j)
  torch::Tensor warped;  // [N, 2] the source points in target pixels (all of them)
};

// Many-to-one coarse GT: a source point's match is the nearest grid point
// (rounding warped / c) if the warp is valid, that grid point exists and lies
// within (c/2)·√2 px; otherwise its label is the dustbin (−1).
CoarseTargets ComputeCoarseTargets(const Warp& warp, const TargetGrid& grid,
                                   const SupervisionOptions& options);

// Fine targets [M, 2] of coarse matches (i_ids into the source points, j_ids
// into the grid): (warped source point − grid point) / 2 / (w/2), i.e. in the
// units of expec_f; inside the window when ‖·‖∞ < 1. Uses the warp of every
// point, valid or not (as the reference does).
torch::Tensor ComputeFineTargets(const torch::Tensor& warped, const torch::Tensor& i_ids,
                                 const torch::Tensor& j_ids, const TargetGrid& grid,
                                 const SupervisionOptions& options);

// The switch label of a pair.
struct SwitchTargets {
  bool valid = false;      // false when fewer than 2 pairs (or degenerate ones) were found
  bool switch_ = false;    // true when image 1 has the larger scale (s < 1)
  double scale = 1.0;      // s = d_A / d_B (caller's order), clamped
  int64_t num_pairs = 0;   // mutual-nearest pairs found (before sampling)
  torch::Tensor spv_scale; // [2] float: [1, 0] = switch, [0, 1] = keep (the reference's format)
};

// Switch GT: mutual-nearest GT pairs (a source point and its GT grid point
// such that the grid point, warped back into the source, has that point as
// its nearest source point), with reprojection errors below the threshold
// both ways; up to switch_max_pairs of them sampled with `generator`
// (deterministic given its state; no sampling when fewer); the mean pairwise
// distance of their points in image 0 (d_A) and image 1 (d_B); s = d_A / d_B.
// The back-warp uses the geometry in the other direction (the inverse
// homography, or the target's depth and T_target→source).
SwitchTargets ComputeSwitchTargets(const PairGeometry& geometry, bool switched,
                                   const torch::Tensor& keypoints, const CoarseTargets& coarse,
                                   const TargetGrid& grid, const SupervisionOptions& options,
                                   at::Generator generator);

// Everything supervised in one pair, from its source keypoints [N, 2].
struct PairTargets {
  TargetGrid grid;
  CoarseTargets coarse;
  SwitchTargets switch_;
};

// Coarse and switch GT of one pair. `target_image` is the (padded) size of the
// target image, which sets the grid; the valid region comes from the geometry.
PairTargets SupervisePair(const PairGeometry& geometry, bool switched,
                          const torch::Tensor& keypoints, ImageSize target_image,
                          const SupervisionOptions& options, at::Generator generator);

// The paper's fine-stage sampling in training: the predicted coarse matches
// padded with random GT matches.
struct FineSamplingOptions {
  // The fine stage sees at most this share of the GT count in all ...
  double max_ratio = 0.2;
  // ... but at least this many GT matches (drawn with replacement).
  int min_gt_pad = 200;

  void Check() const;
};

struct FineSamples {
  torch::Tensor i_ids, j_ids;  // [M] predicted matches kept (in order), then the GT pads
  int64_t num_predicted = 0;   // the first num_predicted rows are predictions
  int64_t num_padded = 0;      // the rest are GT matches
};

// With G GT matches, P predictions and budget T = floor(max_ratio·G): keeps
// all predictions if P ≤ T − min_gt_pad, else a random T − min_gt_pad of them
// (none if that is ≤ 0), without replacement, in ascending order; then pads
// with max(T − kept, min_gt_pad) GT matches drawn uniformly with
// replacement. The total is T when T ≥ min_gt_pad, else min_gt_pad (all GT).
// Without GT matches the predictions are returned unchanged.
FineSamples SampleFineMatches(const torch::Tensor& pred_i_ids, const torch::Tensor& pred_j_ids,
                              const torch::Tensor& gt_i_ids, const torch::Tensor& gt_j_ids,
                              const FineSamplingOptions& options, at::Generator generator);

}  // namespace rcm
