// The map `rcm localize` puts queries into: a COLMAP text model (an rcm sfm
// output's sparse/, or any model folder) with its photos, and for each map
// image the keypoints that have a 3-D point, indexed so that a match landing
// near one takes its point.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "rcm/matching/matches.h"
#include "rcm/sfm/colmap_model.h"

namespace rcm {

struct LocalizationMapImage {
  std::string name;  // the model's image name
  std::string path;  // the photo
  CameraPose pose;             // world to camera, the model's
  ColmapModelCamera camera;    // the model's camera of the image
  // Its keypoints that have a 3-D point, in rcm's pixels (centre of the
  // top-left pixel at (0, 0)), and those points.
  std::vector<Point2f> keypoints;
  std::vector<Vec3> points;
  // keypoints in cells of `cell` px: cell_start[c]..cell_start[c+1] index
  // into `order`, for NearestPoint.
  float cell = 1;
  int cols = 0, rows = 0;
  std::vector<int> cell_start, order;
};

struct LocalizationMap {
  std::filesystem::path model_dir;
  std::vector<LocalizationMapImage> images;  // the model's registered images
  int64_t points = 0;                        // 3-D points of the model
  // The map is an rcm sfm --poses output: its poses were given (fixed while
  // its points were triangulated), not estimated with them.
  bool poses_given = false;
};

// Reads the model in `map` (its sparse/ when it is an rcm sfm output) and
// finds each image under `images`. `snap_radius` (px) sets the index's cells.
// Throws rcm::Error naming the folder or file: no model there, a model with
// no 3-D points, an image of the model missing from `images`.
LocalizationMap LoadLocalizationMap(const std::filesystem::path& map,
                                    const std::filesystem::path& images, double snap_radius);

// Leaves the images named in `names` out of `map`: their photos are not
// matched and their keypoints take no match, while the 3-D points they
// helped triangulate stay, as the other images see them. Throws rcm::Error
// naming a name the map lacks, or when no image would be left.
void RemoveMapImages(LocalizationMap& map, const std::vector<std::string>& names);

// Where `rcm adapt MAP` keeps the weights its rule chose for `method` (rcm
// or rcm-lite; rcm/adapt/adapt.h): MAP/adapted_rcm.safetensors, which rcm
// localize MAP uses when present.
std::filesystem::path AdaptedWeightsPath(const std::filesystem::path& map,
                                         const std::string& method);

// The index of the keypoint of `image` nearest to `p` within `radius` px, or
// -1 when none is.
int NearestPoint(const LocalizationMapImage& image, const Point2f& p, double radius);

}  // namespace rcm
