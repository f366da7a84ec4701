// Detector supervision without SuperPoint (issue 4, "the detector"): the
// paper freezes SuperPoint's encoder and detection head, which we do not
// have, so the head is trained to reproduce a classical corner detector in
// its own 65-class format. The labels are Shi–Tomasi corners (the smaller
// eigenvalue of the smoothed structure tensor), non-maximum suppressed like
// the network's scores (spec §1), one per 8×8 cell at most: the class of a
// cell is the index 8·row + col of its strongest corner, or 64 ("no
// keypoint"). Computed with LibTorch alone, on the training device.
//
// Why this recipe: RCM detects keypoints in the source image only and
// matches them against a dense target grid, so the detector need not be
// repeatable across views; it must pick well-localised, textured points,
// which corners are. The labels come from each training image itself, i.e.
// under every homography, crop, scale and photometric change the pair
// sources draw (a cheap form of homographic adaptation: the head sees the
// same corner definition through all those warps).
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include <torch/torch.h>

namespace rcm {

struct DetectorLabelOptions {
  // Gaussian σ (pixels) of the image pre-smoothing and of the structure
  // tensor's window.
  double image_sigma = 1.0;
  double window_sigma = 1.5;
  // A corner's response must exceed relative_threshold · (the image's
  // largest response) and absolute_threshold (responses of images in [0, 1]
  // with Sobel gradients / 8; flat or noisy images get few labels).
  double relative_threshold = 0.01;
  double absolute_threshold = 1e-5;
  // Non-maximum suppression radius and border, as the network's (spec §1, §4).
  int nms_radius = 4;
  int border = 4;
  // The detector's cell (SuperPoint: 8).
  int cell = 8;

  void Check() const;
};

// The Shi–Tomasi response [B, H, W] of images [B, 1, H, W] in [0, 1].
torch::Tensor CornerResponse(const torch::Tensor& images, const DetectorLabelOptions& options);

// Labels [B, H/cell, W/cell] (int64, 0..cell²; cell² = no keypoint) of images
// [B, 1, H, W] with H, W multiples of the cell. Pixels outside valid[b]
// (height, width), when given, hold no corner.
torch::Tensor CornerLabels(const torch::Tensor& images, const DetectorLabelOptions& options,
                           const std::vector<std::pair<int64_t, int64_t>>& valid = {});

}  // namespace rcm
