// Packing folders of photos into one photo pack (rcm/train/photo_pack.h), the
// OpenCV side of `rcm pack`: decoding, grey conversion, downsizing. Format:
// docs/training_data.md. OpenCV and LibTorch (rcm_learned).
#pragma once

#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

#include "rcm/io/photo_folder.h"

namespace rcm {

struct PackPhotosOptions {
  // Long side of every packed photo at most this (area-averaged; smaller
  // photos are kept as they are). 280 puts the 704 photos of
  // ../shared/data/train_photos in about 38 MB (docs/training_data.md).
  int max_side = 280;
  // Share of photos in the validation split (by a seeded hash of the name).
  double val_fraction = 0.1;
  // Seed of the split hash.
  uint64_t seed = 0;
  // Write over an existing output file (never over an input photo).
  bool force = false;

  void Check() const;
};

struct PackSummary {
  int64_t photos = 0;   // packed
  int64_t train = 0;    // of which in the train split
  int64_t val = 0;      // ... and in the val split
  int64_t resized = 0;  // photos shrunk to max_side
  int64_t skipped = 0;  // unreadable photos (each with a warning)
  int64_t pixel_bytes = 0;
  int64_t file_bytes = 0;  // size of the written pack
  std::vector<std::string> warnings;
};

// Reads every photo of `folders` (ListPhotoFiles; names are relative to their
// folder), converts it to 8-bit grey, shrinks it to max_side, splits it and
// writes one pack to `output`. An unreadable photo is skipped with a warning
// (written to `log` if given, and counted); a folder without any readable
// photo, a missing or empty folder, an output that exists (unless force) or is
// one of the input photos or a folder, are rcm::Errors raised before anything
// is written.
PackSummary PackPhotoFolders(const std::vector<std::string>& folders, const std::string& output,
                             const PackPhotosOptions& options, std::ostream* log = nullptr);

}  // namespace rcm
