// Depth + pose training pairs from a COLMAP reconstruction (issue 31 item 2):
// a text model (cameras.txt, images.txt, points3D.txt) and its images become a
// DepthPairSet (rcm/train/depth_pairs.h) for `rcm pack --colmap-model`.
//
// * Pairs: two images are a candidate when they observe common 3-D points;
//   overlap = shared points / min(points of image 0, points of image 1), the
//   points of an image being the distinct 3-D points it observes (not
//   MegaDepth's definition, which compares depth-map reprojections). Pairs
//   with overlap in [min_overlap, max_overlap] are kept, at most
//   max_pairs_per_image per image, chosen round-robin across overlap bins so
//   that the kept overlaps spread over the range. Deterministic.
// * Depth: per image, from the 3-D points it observes (z in camera
//   coordinates, positive only), projected with the pinhole intrinsics, at the
//   stored image size, then resized (ResizeView) so the long side is at most
//   max_side. Sparse: each point's depth splatted into the pixels within
//   splat_radius (the nearest point to the camera wins). Dense: Delaunay
//   triangulation of the projected points (cv::Subdiv2D), inverse depth
//   interpolated linearly inside triangles (exact for planes) whose longest
//   edge is at most max_triangle_edge px and whose vertex depths differ by at
//   most max_depth_ratio; 0 elsewhere.
// * Cameras: PINHOLE, SIMPLE_PINHOLE, SIMPLE_RADIAL, RADIAL and OPENCV; only
//   the pinhole part (fx, fy, cx, cy) is used: lens distortion is ignored, so
//   a camera with a distortion coefficient above max_distortion (absolute
//   value) is refused unless allow_distortion.
// * Pixel convention: COLMAP puts the centre of the top-left pixel at
//   (0.5, 0.5); rcm at (0, 0) (rcm sfm writes keypoints + 0.5 into COLMAP's
//   database, rcm/sfm/colmap_database.cc). So cx, cy and the 2-D points of
//   the model are shifted by −0.5 here.
#pragma once

#include <torch/torch.h>

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "rcm/sfm/colmap_model.h"
#include "rcm/train/depth_pairs.h"

namespace rcm {

enum class ReconstructionDepth { kSparse, kDense };

// "sparse" / "dense"; throws rcm::Error on another name.
ReconstructionDepth ParseReconstructionDepth(const std::string& name);
std::string ReconstructionDepthName(ReconstructionDepth depth);

struct ReconstructionPairOptions {
  // How depth maps are made from the model's points (see the file comment);
  // dense measured better on buddha (docs/training_data.md).
  ReconstructionDepth depth = ReconstructionDepth::kDense;
  // Overlap range of the kept pairs (shared points / min points per image).
  double min_overlap = 0.1;
  double max_overlap = 0.7;
  // A pair also needs at least this many shared 3-D points.
  int64_t min_shared_points = 16;
  // Each image takes part in at most this many pairs.
  int max_pairs_per_image = 10;
  // Images and depth maps are shrunk so the long side is at most this (never
  // enlarged); 0 keeps the stored size.
  int max_side = 640;
  // Sparse depth: radius in px (stored size) of each point's splat.
  int splat_radius = 2;
  // Dense depth: longest triangle edge in px (stored size) that is filled.
  double max_triangle_edge = 32;
  // Dense depth: largest ratio of a triangle's vertex depths that is filled.
  double max_depth_ratio = 1.15;
  // A 3-D point is used for an image's depth only when its pinhole projection
  // lies within this many px of the keypoint that observes it (drops points
  // the ignored distortion or a bad track put elsewhere).
  double max_reprojection_error = 4;
  // Largest absolute distortion coefficient accepted (k1, k2, p1, p2) ...
  double max_distortion = 0.05;
  // ... unless this is set (the distortion is then ignored all the same).
  bool allow_distortion = false;

  void Check() const;
};

// Pinhole intrinsics of a COLMAP camera in rcm's pixel convention (cx, cy
// shifted by −0.5). Throws rcm::Error naming the camera on an unsupported
// model, a wrong parameter count, or distortion above the options' bound.
struct PinholeCamera {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  int width = 0, height = 0;
};
PinholeCamera PinholeFromColmap(int64_t camera_id, const ColmapModelCamera& camera,
                                const ReconstructionPairOptions& options);

// A selected pair: indices into ColmapModel::images.
struct ReconstructionPair {
  int64_t image0 = 0, image1 = 0;
  int64_t shared = 0;
  double overlap = 0;
};

// The pairs kept by the options' overlap rules, from each image's distinct
// observed 3-D point ids (sorted or not).
std::vector<ReconstructionPair> SelectReconstructionPairs(
    const std::vector<std::vector<int64_t>>& image_points,
    const ReconstructionPairOptions& options);

// A point seen by an image: its position (rcm pixels, stored size) and depth.
struct ProjectedPoint {
  double x = 0, y = 0, depth = 0;
};

// A depth map [height, width] float32 from projected points (options.depth
// chooses sparse or dense); points with depth <= 0 or outside are ignored.
torch::Tensor DepthFromPoints(const std::vector<ProjectedPoint>& points, int width, int height,
                              const ReconstructionPairOptions& options);

struct ReconstructionPairsResult {
  DepthPairSet set;                       // the pairs, at max_side
  std::vector<ReconstructionPair> pairs;  // the same pairs, with their overlaps
  int64_t images = 0;                     // images in the model
  int64_t images_used = 0;                // images in at least one pair
  double mean_valid_depth = 0;            // share of pixels with depth, over used images
};

// Reads the text model in `model_dir` and the images it names from
// `images_dir` and builds the pairs. Throws rcm::Error naming the file on a
// missing or corrupt model file, an image that is missing or whose size
// differs from its camera's, an unsupported or distorted camera, or when no
// pair falls in the overlap range.
ReconstructionPairsResult PairsFromReconstruction(const std::filesystem::path& model_dir,
                                                  const std::filesystem::path& images_dir,
                                                  const ReconstructionPairOptions& options = {});

}  // namespace rcm
