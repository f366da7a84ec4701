// Camera models on disk: COLMAP's text reconstruction (cameras.txt,
// images.txt, points3D.txt) and ground-truth camera lists in the format of
// ../shared/data/sfm/*/cameras.txt:
//   NAME WIDTH HEIGHT FX FY CX CY QW QX QY QZ TX TY TZ
// (pinhole intrinsics; world to camera x = R·X + t, R from the unit
// quaternion, COLMAP's convention; '#' comments).
#pragma once

#include <array>
#include <filesystem>
#include <map>
#include <string>
#include <utility>
#include <vector>

namespace rcm {

using Vec3 = std::array<double, 3>;
using Mat3 = std::array<std::array<double, 3>, 3>;

// A camera pose, world to camera: x = R·X + t.
struct CameraPose {
  Mat3 R{};
  Vec3 t{};
  Vec3 Centre() const;  // −Rᵀ·t
};

// The Euclidean distance between two points (camera centres, 3-D points).
double Distance(const Vec3& a, const Vec3& b);

// Rotation matrix of a quaternion (qw, qx, qy, qz), normalised first.
Mat3 QuaternionToRotation(double qw, double qx, double qy, double qz);
// The unit quaternion (qw, qx, qy, qz), qw >= 0, of a rotation matrix.
std::array<double, 4> RotationToQuaternion(const Mat3& R);

struct GroundTruthCamera {
  std::string name;
  int width = 0, height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  CameraPose pose;
};

// Throws rcm::Error naming the file and line on a missing file, a line
// without 14 fields, a non-number, a zero quaternion, or a repeated name.
std::vector<GroundTruthCamera> ReadGroundTruthCameras(const std::filesystem::path& path);

// The folder holding a COLMAP text model given `dir`: dir itself, or
// dir/sparse when only it has images.txt (an rcm sfm output folder).
std::filesystem::path ColmapModelFolder(const std::filesystem::path& dir);

// ColmapModelFolder(map) for a map that must hold a model: throws rcm::Error
// naming `map` when it is not a folder or holds no images.txt there or in
// sparse/ (rcm localize and rcm adapt take such a folder).
std::filesystem::path FindColmapTextModel(const std::filesystem::path& map);

// The lines of a text file of these formats with their numbers (from 1),
// without '#' comments (whole lines; with inline_comments also the rest of a
// line after '#') and blank lines. Throws rcm::Error naming the file when it
// is missing or unreadable.
std::vector<std::pair<int, std::string>> ReadDataLines(const std::filesystem::path& path,
                                                       bool inline_comments = false);

// Known cameras from either a cameras file (ReadGroundTruthCameras) or a
// folder holding a COLMAP text model (or an rcm sfm output, its sparse/),
// whose cameras must be PINHOLE or SIMPLE_PINHOLE (rcm::Error naming the
// image and model otherwise). Names are the model's image names.
std::vector<GroundTruthCamera> ReadKnownCameras(const std::filesystem::path& path);

// One keypoint of an image in images.txt, in COLMAP's pixel convention (the
// centre of the top-left pixel at (0.5, 0.5)); point3d_id −1 when the keypoint
// has no 3-D point.
struct ColmapPoint2D {
  double x = 0, y = 0;
  int64_t point3d_id = -1;
};

struct ColmapImage {
  int64_t id = 0;
  int64_t camera_id = 0;
  std::string name;
  CameraPose pose;
  int64_t observations = 0;  // 2-D points with a 3-D point
  std::vector<ColmapPoint2D> points2d;  // every keypoint of the points line, in order
};

// A camera of cameras.txt: CAMERA_ID MODEL WIDTH HEIGHT PARAMS[].
struct ColmapModelCamera {
  std::string model;  // "PINHOLE", "SIMPLE_RADIAL", ...
  int width = 0, height = 0;
  std::vector<double> params;  // COLMAP's order for the model (pixel centres at +0.5)
};

struct ColmapPoint {
  int64_t id = 0;  // POINT3D_ID
  Vec3 xyz{};
  double error = 0;    // mean reprojection error (px)
  int64_t track = 0;   // observations
};

struct ColmapModel {
  std::map<int64_t, std::vector<double>> camera_params;  // by camera id
  std::map<int64_t, ColmapModelCamera> cameras;               // by camera id (same params)
  std::vector<ColmapImage> images;
  std::vector<ColmapPoint> points;
};

// Reads `dir`/{cameras,images,points3D}.txt. Throws rcm::Error naming the
// file and line when one is missing or malformed.
ColmapModel ReadColmapTextModel(const std::filesystem::path& dir);

}  // namespace rcm
