// A fixed, seeded set of synthetic homography pairs written to disk in the
// HPatches layout, so that `rcm eval homography` reads it like any benchmark
// (issue 31 item 1: a validation set large enough to choose a model on).
// Pairs come from one split of a photo pack (the val split: photos the
// trainer never draws from) through the trainer's own generator
// (rcm/train/homography_pairs.h), with one preset of view and photometric
// ranges per kind:
//   viewpoint     strong perspective, scale up to 1.5x        folders v_synth_NNN
//   scale         scale change 2-6x (either direction)        folders s_synth_NNN
//   illumination  near-identical views, strong photometry     folders i_synth_NNN
// (HPatches' v_ / i_ prefixes put the first and last in its viewpoint and
// illumination subsets; s_ counts in the overall figures only.)
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "rcm/train/homography_pairs.h"
#include "rcm/train/photo_pack.h"

namespace rcm {

enum class SyntheticPairKind { kViewpoint, kScale, kIllumination };
std::string SyntheticPairKindName(SyntheticPairKind kind);  // "viewpoint", "scale", "illumination"
// Throws rcm::Error on a name other than those three.
SyntheticPairKind ParseSyntheticPairKind(const std::string& name);

// The generator's options for `kind` at width x height (the presets above;
// the table in docs/eval.md lists their ranges).
HomographyPairOptions SyntheticPairPreset(SyntheticPairKind kind, int width, int height);

struct SyntheticHomographySetOptions {
  SyntheticPairKind kind = SyntheticPairKind::kViewpoint;
  // Pairs written; photos are used in turn (pair i from usable photo i mod n),
  // each pair with its own generator state.
  int count = 100;
  // Image size of both views (multiples of 16).
  int width = 640;
  int height = 480;
  // Seed of every draw: the same pack, options and seed give the same files.
  uint64_t seed = 0;
  // Photos whose shorter side is below this are skipped, so that views keep
  // real detail instead of upsampling a small photo (0: use every photo).
  int min_photo_side = 480;
  // Replace the files of an existing set in the output folder.
  bool force = false;

  void Check() const;
};

struct SyntheticHomographyPairInfo {
  std::string sequence;  // folder name, e.g. "s_synth_007"
  std::string photo;     // the photo it was drawn from
  double scale = 1.0;    // content of image 2 appears this many times larger than in image 1
};

struct SyntheticHomographySet {
  std::vector<SyntheticHomographyPairInfo> pairs;
  int64_t photos_used = 0;     // distinct photos that passed min_photo_side
  int64_t photos_skipped = 0;  // photos below min_photo_side
};

// Writes `options.count` sequences into `dir` (created if missing): per pair
// a folder with 1.png, 2.png (8-bit grey) and H_1_2 (image-1 pixels to
// image-2 pixels), and `dir`/set.json describing the set (kind, seed, size,
// preset, pack, per-pair photo and scale). Throws rcm::Error when no photo of
// `photos` is large enough, when `dir` exists as a file, or when `dir`
// already holds a set.json or *_synth_* folders and `force` is off.
SyntheticHomographySet WriteSyntheticHomographySet(const PhotoPack& photos,
                                                   const std::filesystem::path& dir,
                                                   const SyntheticHomographySetOptions& options);

}  // namespace rcm
