// The packed training set: every training photo in one safetensors file, so
// that it travels with the code to a machine without OpenCV (issue 4 item 5).
// This is the core side (LibTorch only): reading, writing from tensors, and the
// stable train/val split. Reading folders of image files is the OpenCV layer's
// job (rcm/io/photo_folder.h, `rcm pack`). Format: docs/training_data.md.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <torch/torch.h>

namespace rcm {

// The version written to (and required in) the pack's metadata.
inline constexpr int kPhotoPackVersion = 1;

enum class PhotoSplit { kTrain, kVal };

// "train" / "val"; ParsePhotoSplit throws rcm::Error on anything else.
std::string PhotoSplitName(PhotoSplit split);
PhotoSplit ParsePhotoSplit(const std::string& name);

// The split of a photo, fixed by a seeded 64-bit FNV-1a hash of its name: val
// when hash / 2^64 < val_fraction. Does not depend on the other photos, their
// order or the folder the name is relative to, so the split stays stable when
// photos are added or removed.
PhotoSplit SplitForName(const std::string& name, double val_fraction, uint64_t seed);

struct PackedPhoto {
  std::string name;    // path relative to its source folder, '/'-separated
  std::string folder;  // the source folder as given to the packer (for logs)
  PhotoSplit split = PhotoSplit::kTrain;
  torch::Tensor pixels;  // [H, W] uint8, CPU, grey
};

struct PhotoPack {
  std::vector<PackedPhoto> photos;  // in pack order (the packer's sorted order)
  double val_fraction = 0.1;        // as packed (metadata)
  uint64_t seed = 0;                // as packed (metadata)
  int max_side = 0;                 // as packed (metadata), 0 = unknown
  std::string source;               // the file it was read from, or ""

  int64_t size() const { return static_cast<int64_t>(photos.size()); }
  // The photos of one split, in pack order (pixels shared, not copied).
  PhotoPack Split(PhotoSplit split) const;
  // Total bytes of pixel data.
  int64_t PixelBytes() const;
};

// Reads a pack written by WritePhotoPack. Throws rcm::Error naming the file on
// a missing or corrupt file, a file that is not a photo pack, a different pack
// version, metadata that disagrees with the tensors (count, names, splits), or
// a photo tensor that is not [H, W] uint8.
PhotoPack ReadPhotoPack(const std::string& path);

// Writes `pack` to `path` (safetensors: tensors photo.<i>, metadata as in
// docs/training_data.md), atomically (a temporary file renamed). Throws
// rcm::Error on a photo that is not [H, W] uint8 or an empty pack.
void WritePhotoPack(const std::string& path, const PhotoPack& pack);

}  // namespace rcm
