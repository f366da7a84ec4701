// Reading depth + pose training pairs from files (MegaDepth / ScanNet style)
// into a DepthPairSet (rcm/train/depth_pairs.h), the OpenCV side of
// `rcm pack --depth-pairs`. Format: docs/training_data.md.
//
// Index file: one pair per line, '#' starts a comment, blank lines ignored:
//   image0 image1 depth0 depth1 K0(9) K1(9) T_0to1(16)
// 38 whitespace-separated fields; paths relative to `root` (default: the
// index file's folder) unless absolute; K row-major for the stored image
// size; T_0to1 row-major 4x4 mapping camera-0 to camera-1 coordinates (the
// SuperGlue pairs format with the two rotation fields replaced by depth paths).
// Depth files: 16-bit PNG in millimetres (0 = invalid), or safetensors with
// one F32/F16/F64 tensor named "depth" [H, W] in metres (0 = invalid).
#pragma once

#include <string>

#include <torch/torch.h>

#include "rcm/train/depth_pairs.h"

namespace rcm {

struct DepthIndexOptions {
  // Folder the relative paths of the index are read from; "" = the index
  // file's folder.
  std::string root;
  // When > 0, images and depth maps are shrunk so the long side is at most
  // this when packing (K follows; ResizeView); 0 keeps the stored size.
  int max_side = 0;

  void Check() const;
};

// Reads a depth map file (see above) as float32 metres [H, W]. Throws
// rcm::Error naming the file when it is missing, unreadable, not 16-bit
// single-channel (PNG), or lacks a 2-d "depth" tensor (safetensors).
torch::Tensor ReadDepthMap(const std::string& path);

// Writes a depth map [H, W] in metres as a 16-bit PNG in millimetres (rounded;
// 0 stays invalid). Throws rcm::Error on depth above 65.535 m or an I/O error.
void WriteDepthPng(const std::string& path, const torch::Tensor& depth_m);

// Reads every pair of the index. Throws rcm::Error naming the index file and
// line on a malformed line (field count, a number that does not parse), and
// naming the file on an unreadable image or depth map or a depth map whose
// size differs from its image's.
DepthPairSet ReadDepthPairsIndex(const std::string& index_path, const DepthIndexOptions& options = {});

}  // namespace rcm
