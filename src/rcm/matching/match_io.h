// Match files: what `rcm match --output` writes and `rcm eval` and the tests
// read back.
//
// Text (any name not ending in .json): numpy.loadtxt(path) gives an N x 5
// array. Lines starting with '#' are comments; the writer puts one
// "# key: value" line per field of MatchFileInfo at the top, then
//   # columns: x0 y0 x1 y1 confidence
// and one match per line, "x0 y0 x1 y1 confidence", in pixels of the given
// images (OpenCV convention: (0, 0) is the centre of the top-left pixel),
// values in the shortest form that reads back to the same float. Source
// keypoints are not stored in text files.
//
// JSON (name ends in .json):
//   {"method": "sift", "image0": "...", "image1": "...", "size0": [w, h],
//    "size1": [w, h], "switched": false, "switch_probability": 0.0,
//    "num_matches": N, "matches": [[x0, y0, x1, y1, c], ...],
//    "num_source_keypoints": K, "source_keypoints": [[x, y], ...]}
#pragma once

#include <array>
#include <string>
#include <vector>

#include "rcm/matching/matches.h"

namespace rcm {

// Where the matches came from; written to the file's header.
struct MatchFileInfo {
  // Matcher name ("rcm", "sift", ...).
  std::string method;
  // The image paths as given on the command line.
  std::string image0;
  std::string image1;
  // Image sizes [width, height] in pixels; [0, 0] when unknown.
  std::array<int, 2> size0 = {0, 0};
  std::array<int, 2> size1 = {0, 0};
};

struct MatchFile {
  MatchFileInfo info;
  // points, confidence, switched, switch_probability; source_keypoints only
  // from JSON files.
  Matches matches;
};

// Writes (overwriting) `path`: JSON when the name ends in .json, text
// otherwise. The file is written as `path`.tmp and renamed, so `path` is
// either the whole new file or untouched. Throws rcm::Error naming the path when its folder does
// not exist, the matches' arrays have different lengths, or writing fails.
void WriteMatches(const std::string& path, const Matches& matches, const MatchFileInfo& info);

// The bytes WriteMatches(path, ...) writes (JSON when path ends in .json),
// for a caller that stores them elsewhere (rcm sfm's shards, issue 19).
// Throws as WriteMatches does on bad matches.
std::string FormatMatches(const std::string& path, const Matches& matches,
                          const MatchFileInfo& info);

// Writes `bytes` to `path` whole or not at all: as `path`.tmp, then renamed
// over `path`. Throws rcm::Error naming the path when its folder does not
// exist or writing fails.
void WriteFileWhole(const std::string& path, const std::string& bytes);

// Keypoint files (rcm sfm's per-image keypoints, OUTPUT/keypoints/): a header
// ("# rcm keypoints", "# image: NAME", "# num_keypoints: N", "# columns: x y")
// and one "x y" row per keypoint in the shortest form that reads back to the
// same float. FormatKeypoints gives the bytes; throws rcm::Error on a
// non-finite keypoint or a name with a line break.
std::string FormatKeypoints(const std::vector<Point2f>& keypoints, const std::string& image);
// Reads one back; throws rcm::Error naming the path and line on a missing,
// malformed or truncated file.
std::vector<Point2f> ReadKeypoints(const std::string& path);

// Reads a file written by WriteMatches (JSON when the name ends in .json).
// Text files may also be bare "x0 y0 x1 y1 c" rows without a header. Throws
// rcm::Error naming the path and line (text) or key (JSON) on a missing or
// malformed file, or one whose num_matches disagrees with its rows.
MatchFile ReadMatches(const std::string& path);

// Refuses to write `output` over one of `inputs`: throws rcm::Error when
// `output` is, after resolving "..", symlinks and hard links, the same file as
// one of them. `what` names the output in the message (e.g. "--output").
void CheckOutputIsNotInput(const std::string& output, const std::vector<std::string>& inputs,
                           const std::string& what);

}  // namespace rcm
