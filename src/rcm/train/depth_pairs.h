// Depth + pose training pairs (MegaDepth / ScanNet style, issue 4 item 1):
// two grey images, their depth maps, intrinsics K0, K1 and the relative pose
// T_0to1; ground truth by warping with depth (rcm/train/supervision.h:
// WarpByDepth, with its depth consistency check and invalid-depth masks).
//
// The core side (LibTorch only) reads the pairs from a depth pack, one
// safetensors file like the photo pack; the OpenCV layer builds one from an
// index of image and depth files (rcm/packs/depth_pairs_reader.h, `rcm pack
// --depth-pairs`). Formats: docs/training_data.md.
//
// Pixel convention (spec): pixel centres at integer coordinates. Resizing an
// image from W to W' pixels maps x to (x + 0.5)·W'/W − 0.5, and K is scaled the
// same way (ScaleIntrinsics), so depth warps stay exact after resizing.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <torch/torch.h>

#include "rcm/train/homography_pairs.h"
#include "rcm/train/pair_source.h"

namespace rcm {

inline constexpr int kDepthPackVersion = 1;

// One recorded pair, at its stored resolution.
struct DepthPairRecord {
  std::string name;              // "image0 image1" (as in the index), for logs
  torch::Tensor image0, image1;  // [H0, W0], [H1, W1] uint8 grey
  torch::Tensor depth0, depth1;  // float32 metres, same size as its image; 0 = invalid
  torch::Tensor K0, K1;          // [3, 3] float64, for the stored image size
  torch::Tensor T_0to1;          // [4, 4] float64: camera-0 coordinates → camera-1 coordinates
  std::vector<std::string> files;  // the files it was read from, if any (not packed)

  // Throws rcm::Error naming the pair on a missing tensor, a wrong dtype or
  // shape, a depth map whose size differs from its image's, or non-finite
  // or negative depth, K or T values.
  void Check() const;
};

struct DepthPairSet {
  std::vector<DepthPairRecord> pairs;
  std::string source;  // the file it was read from, or ""

  int64_t size() const { return static_cast<int64_t>(pairs.size()); }
};

// Reads a depth pack. Throws rcm::Error naming the file on a missing or
// corrupt file, one that is not a depth pack or has another version, or a pair
// that fails DepthPairRecord::Check.
DepthPairSet ReadDepthPack(const std::string& path);

// Writes a depth pack (tensors image0.<i>, image1.<i>, depth0.<i>, depth1.<i>,
// K0.<i>, K1.<i>, T_0to1.<i>; metadata format, version, names), atomically.
// Checks every pair first; refuses an empty set.
void WriteDepthPack(const std::string& path, const DepthPairSet& set);

// K for an image resized from `from` to `to` pixels (pixel centres at integer
// coordinates): x' = (x + 0.5)·sx − 0.5, y' likewise. float64 [3, 3].
torch::Tensor ScaleIntrinsics(const torch::Tensor& K, ImageSize from, ImageSize to);

// The size a `size` image is resized to so that its long side is at most
// `max_long_side` (never enlarged) and, when `multiple` > 1, each side is
// rounded to a multiple of it (at least one multiple).
ImageSize FitSize(ImageSize size, int max_long_side, int multiple);

// Resizes an image [H, W] (uint8 or float) with area averaging when shrinking
// (bilinear when enlarging) and its depth [H, W] by nearest neighbour (so
// invalid zeros never blend with valid depth), and scales K to match.
struct ResizedView {
  torch::Tensor image;  // same dtype as the input
  torch::Tensor depth;  // float32
  torch::Tensor K;      // float64 [3, 3]
};
ResizedView ResizeView(const torch::Tensor& image, const torch::Tensor& depth,
                       const torch::Tensor& K, ImageSize to);

struct DepthPairOptions {
  // Both images are resized so the long side is at most this (never
  // enlarged), each side rounded to a multiple of 16 (RCM and RCM-Lite
  // strides); K follows. The reference trains MegaDepth at 640 (LoFTR) or 832.
  int max_long_side = 640;
  // Swaps the two images (and the pose) of a pair with probability 1/2, so
  // that the larger-scale image is the source as often as the target.
  bool random_swap = true;
  // Photometric changes on each image (off: recorded photos are real).
  bool photometric = false;
  PhotometricOptions photometric_options;
  // The depth is known only at some pixels (a reconstruction's points, rcm
  // pack --colmap-model): the pairs' geometry is marked sparse_depth, so
  // source points without depth are ignored by the coarse loss instead of
  // sent to the dustbin (PairGeometry::sparse_depth).
  bool sparse_depth = false;

  void Check() const;
};

class DepthPairSource : public PairSource {
 public:
  // Checks the options and every pair; throws rcm::Error on an empty set.
  DepthPairSource(std::shared_ptr<const DepthPairSet> pairs, DepthPairOptions options = {});

  int64_t size() const override;
  // Pair `index`, resized (DepthPairOptions), possibly swapped; geometry =
  // PairGeometry::FromDepth(depth0, depth1, K0, K1, T_0to1, inverse).
  TrainingPair Get(int64_t index, at::Generator& generator) const override;
  std::string Describe() const override;

 private:
  std::shared_ptr<const DepthPairSet> pairs_;
  DepthPairOptions options_;
};

}  // namespace rcm
