// hloc's files from a run of `rcm match --pairs` (issue 32): features.h5 (per
// image: keypoints [N, 2] float32 in pixels, (0, 0) the centre of the
// top-left pixel, hloc's convention; image_size [2] = (width, height)) and
// matches.h5 (per pair, group "name0/name1" with '/' in each name replaced
// by '-': matches0 [N0] int32, the index of image 1's keypoint matched to
// each keypoint of image 0 or -1, and matching_scores0 [N0] float32), so that
// an hloc user runs hloc's triangulation and localisation on rcm's matches.
//
// Dense and semi-dense matchers give per-pair points, not per-image
// keypoints: the points of each image are merged across its pairs by
// BuildTracks (rcm/sfm/tracks.h, quantisation: points within merge_radius
// become one keypoint, hloc's approach for dense matchers without its grid),
// and within a pair the most confident match of a keypoint is kept.
#pragma once

#include <cstdint>
#include <string>

#include "rcm/sfm/tracks.h"

namespace rcm {

struct HlocExportOptions {
  // The run: its pairs file, the image folder its names are relative to
  // (not read), and the folder of its match files (PairMatchFileName).
  std::string pairs_file;
  std::string match_dir;
  // The match files' format, as the run wrote them: ".txt" or ".json".
  std::string extension = ".txt";
  // The files written (replaced when they exist; each whole or not at all).
  std::string features_path;
  std::string matches_path;
  // Keypoint merging across pairs (kQuantize; kNone keeps every point).
  TrackOptions tracks = {TrackMerging::kQuantize, 2.0, 1.5};

  void Check() const;
};

struct HlocExportResult {
  int images = 0;
  int pairs = 0;           // pairs exported (lines with a complete match file)
  int missing = 0;         // pair lines without a complete match file (failed pairs)
  int64_t keypoints = 0;   // over all images
  int64_t matches = 0;     // kept matches over all pairs
  int64_t raw_matches = 0; // matches in the files
};

// Writes the two files from the run's match files. Throws rcm::Error naming
// the file when the pairs file is missing, no pair has a match file, or an
// HDF5 file cannot be written; and when rcm was built without HDF5.
HlocExportResult ExportHloc(const HlocExportOptions& options);

// hloc's pair key: name0 and name1 with '/' replaced by '-', joined by '/'.
std::string HlocPairKey(const std::string& name0, const std::string& name1);

}  // namespace rcm
