// How `rcm adapt` divides a map (adapt.h): a quarter of its images held
// aside, never seen by training, and the judging pairs that decide whether
// the adapted weights are kept (docs/localization.md, "The rule"). Pure
// geometry on a COLMAP model: no images are read.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "rcm/eval/pose_benchmark.h"
#include "rcm/sfm/colmap_model.h"

namespace rcm {

struct MapSplitOptions {
  // Share of the map's images held aside (rounded to the nearest count)...
  double held_share = 0.25;
  // ... but at least this many; at least two images must remain to train on.
  int min_held = 2;
  // A judging pair shares at least this many 3-D points of the map.
  int64_t min_shared_points = 15;
  // At most this many judging pairs (0: all): each held-aside image gets an
  // equal quota of its pairs (those it shares with later held-aside images
  // are its too), taken at evenly spaced ranks by shared points, so that
  // narrow and wide baselines are both judged. Each judging pair is two RCM
  // matchings (start and adapted); a 54-view map has about 150.
  int max_judging_pairs = 60;
  void Check() const;
};

struct MapSplit {
  // Image names of the model, sorted: those training may use and those held
  // aside, spread evenly over the sorted names (a sequence's order).
  std::vector<std::string> supervising, held;
  // Pairs of the map's images that include a held-aside image and share
  // min_shared_points 3-D points (at most max_judging_pairs of them): the
  // pinhole part of each camera (in rcm's pixels) and the relative pose of
  // the map's cameras, for rcm eval pose. Sorted by name.
  std::vector<PosePair> judging;
  // The pairs of supervising images that share min_shared_points 3-D points,
  // by name (sorted).
  std::vector<std::pair<std::string, std::string>> covisible;
};

// Throws rcm::Error when the model has too few images to hold min_held aside
// and keep two, or a camera is not pinhole-like (PinholeFromColmap's checks,
// with the distortion bound of ReconstructionPairOptions).
MapSplit SplitMap(const ColmapModel& model, const MapSplitOptions& options = {});

// The map's unit of position error: the median over its images of the
// distance from a camera centre to the nearest other image's. A
// reconstructed map's scale is its own (no metres), so rcm adapt's rule
// measures the held-aside images' position errors in these spacings.
// Throws rcm::Error for fewer than two images or all centres in one place.
double MapCameraSpacing(const ColmapModel& model);

}  // namespace rcm
