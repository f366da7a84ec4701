// Query cameras for `rcm localize`: hloc's query list, one query per line,
//   NAME MODEL WIDTH HEIGHT PARAMS...
// with COLMAP's camera models and parameter order (Aachen's
// day_time_queries_with_intrinsics.txt), and the undistortion that brings a
// query's pixels to the pinhole camera the pose solver takes.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "rcm/geometry/absolute_pose.h"
#include "rcm/matching/matches.h"
#include "rcm/sfm/colmap_model.h"

namespace rcm {

struct QueryCamera {
  std::string name;           // relative to the query image folder
  ColmapModelCamera camera;  // COLMAP's model name, size and parameters
};

// The models understood and their parameter counts: SIMPLE_PINHOLE (f, cx,
// cy), PINHOLE (fx, fy, cx, cy), SIMPLE_RADIAL (f, cx, cy, k), RADIAL (f, cx,
// cy, k1, k2), OPENCV (fx, fy, cx, cy, k1, k2, p1, p2).
// Parses one line (no comment, not blank). Throws rcm::Error saying what is
// wrong: too few fields, an unknown model, a parameter count that is not the
// model's, a non-number, a non-positive size or focal length, a principal
// point outside the image, distortion that is not finite.
QueryCamera ParseQueryCamera(const std::string& line);

// Reads a query list ('#' comments and blank lines skipped). Throws rcm::Error
// naming the file and line: a missing file, a bad line (as ParseQueryCamera),
// a repeated name, or no query at all.
std::vector<QueryCamera> ReadQueryList(const std::filesystem::path& path);

// Writes `queries` as a query list that ReadQueryList reads back (full
// precision), whole or not at all. Throws rcm::Error on a name with white
// space (the list is split on it) or when it cannot write.
void WriteQueryList(const std::filesystem::path& path, const std::vector<QueryCamera>& queries);

// A pinhole camera from "f", "fx,fy" or "fx,fy,cx,cy" (rcm sfm's --camera,
// principal point at the centre unless given) for an image of `size`.
// Throws rcm::Error on anything else.
ColmapModelCamera PinholeCameraFromSpec(const std::string& spec, const cv::Size& size);

// Points of an image seen by `camera`, in rcm's pixels (centre of the
// top-left pixel at (0, 0)), as pixels of the distortion-free pinhole camera
// `intrinsics` (COLMAP's pixel convention, the one of the camera's
// parameters): the input to EstimateAbsolutePose.
std::vector<cv::Point2d> UndistortToPinhole(const ColmapModelCamera& camera,
                                            const std::vector<Point2f>& points,
                                            PinholeIntrinsics* intrinsics);

}  // namespace rcm
