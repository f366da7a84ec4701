// Overlap zoom: a second pass for pairs with a large scale change. When the
// first pass's epipolar inliers say that the source (larger-scale) image sees
// its part of the scene at `gap` times the target's scale, the target is
// cropped to where those inliers lie, the crop enlarged towards the source's
// scale, and the pair matched again. Why: at 2-6x the first pass's matches
// are often right but their target points, a 1/8 cell plus a fine offset at
// 1/2 of the small-scale image, are too coarse: an error of one target pixel
// is `gap` source pixels, and a homography fitted to the small overlap is
// extrapolated over the whole image (models/MODEL_CARD.md, "Overlap zoom").
// In the enlarged crop both views have about the same scale and each target
// pixel is 1/zoom of the original's. The second pass keeps the first pass's
// source (Matcher::MatchWithSource0): shown the crop at about the source's
// scale, RCM's switcher often made the blurred crop the source, where the
// detector finds few keypoints (on the train-split design set, 2-6x acc@3
// 0.417 -> 0.433 with the source kept). A scale search inside the zoom
// (both flags) still picks its own passes' sources: it has no fixed-source
// form.
#pragma once

#include <memory>

#include <opencv2/core.hpp>

#include "rcm/matching/matcher.h"
#include "rcm/matching/matches.h"

namespace rcm {

struct OverlapZoomOptions {
  // Scale gap (source spread / target spread of the first pass's inliers) at
  // or above which the zoom pass runs (> 1; 0: off).
  double gap = 0.0;
  // The crop: the target inliers' bounding box grown by this share of its
  // size on each side, plus `margin_px`.
  double margin = 0.15;
  double margin_px = 8.0;
  // The zoom pass replaces the first when its inliers reach both
  // `min_inliers` and `min_inlier_share` of the first pass's.
  int min_inliers = 20;
  double min_inlier_share = 0.5;
  // Epipolar distance (px, in the given images) of an inlier of the
  // fundamental matrix that both passes are scored with.
  double inlier_threshold = 3.0;
  // The matcher's own resize (MatcherOptions::resize_long_side), done here
  // first so that the enlarged crop is matched at its size; the matcher
  // given must not resize (0: none).
  int resize_long_side = 0;
  // Each resized side is rounded to a multiple of this (RCM: its coarse
  // stride, as its own resize does), so that a pair the zoom leaves alone is
  // matched exactly as the matcher alone would match it.
  int resize_stride = 1;

  // Throws rcm::Error naming the first bad field.
  void Check() const;
};

// What the zoom did, for logs and tests.
struct OverlapZoomTrace {
  double gap = 0.0;       // measured on the first pass (0: too few inliers)
  int first_inliers = 0;  // of the first pass
  bool zoomed = false;    // the zoom pass ran
  double zoom = 1.0;      // the crop's enlargement
  cv::Rect crop;          // in the target image (as resized by resize_long_side)
  int zoom_matches = 0;
  int zoom_inliers = 0;
  bool kept = false;      // the zoom pass's matches were returned
};

// Runs `matcher` on (image0, image1) and, where the first pass's scale gap is
// at least options.gap, once more with its target cropped and enlarged;
// returns the first pass or the zoom pass (see OverlapZoomOptions), its points
// in the given images' pixels. The target is the image that is not the
// source (Matches::switched), and stays the source in the zoom pass. A first
// pass with fewer than 8 inliers is returned as it is.
Matches MatchWithOverlapZoom(Matcher& matcher, const cv::Mat& image0, const cv::Mat& image1,
                             const OverlapZoomOptions& options, OverlapZoomTrace* trace = nullptr);

// MatchWithOverlapZoom in two steps, for a matcher that computes the first
// pass its own way (ImageSetMatcher: from its cached per-image features) and
// reads the images only for a pair that zooms. Both take the images as the
// matcher sees them (options.resize_long_side is not applied here).
// PlanOverlapZoom: from the first pass's matches and the target's size (the
// image that is not the source), whether the zoom pass runs; *trace receives
// the gap, the first pass's inliers, the crop and the enlargement.
bool PlanOverlapZoom(const Matches& first, cv::Size target_size, const OverlapZoomOptions& options,
                     OverlapZoomTrace* trace);
// RunOverlapZoom: the zoom pass that `plan` (PlanOverlapZoom's true trace)
// describes; returns it or `first`, as MatchWithOverlapZoom does.
Matches RunOverlapZoom(Matcher& matcher, const cv::Mat& image0, const cv::Mat& image1,
                       Matches first, const OverlapZoomOptions& options,
                       const OverlapZoomTrace& plan, OverlapZoomTrace* trace = nullptr);

// `inner` behind the Matcher interface with the zoom above.
std::unique_ptr<Matcher> CreateOverlapZoomMatcher(std::unique_ptr<Matcher> inner,
                                                  OverlapZoomOptions options);

}  // namespace rcm
