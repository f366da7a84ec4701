// The COLMAP half of rcm sfm (FinishSfm, reconstruction.h): the plan's
// matches into COLMAP's database (or COLMAP's own SIFT for colmap-sift),
// COLMAP's geometric verification, and the model: triangulated at the known
// cameras (--poses) or reconstructed by COLMAP's mapper. Each stage says
// what it runs through the options' progress stream and logs COLMAP's
// output into OUTPUT/logs (the runner's).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "rcm/sfm/colmap_runner.h"
#include "rcm/sfm/reconstruction.h"

namespace rcm {

// "rcm sfm: LINE" on the options' progress stream (none: silent).
void SfmProgress(const SfmOptions& o, const std::string& line);

// colmap-sift: COLMAP's SIFT extraction (one shared camera unless
// single_camera is off; --camera as a fixed PINHOLE) and matching of the
// plan's pairs (exhaustive, or pairs.txt) into the database at db_path.
void MatchWithColmapSift(const SfmPlan& plan, const ColmapRunner& colmap,
                         const std::string& db_path);

// The database ids ImportSfmMatches gave the plan's images and, with known
// cameras, their cameras (in the plan's order).
struct SfmDatabaseIds {
  std::vector<int64_t> images, cameras;
};

// rcm's matchers: the match files of OUTPUT/matches (all of the plan's
// pairs) and the keypoint files of OUTPUT/keypoints (an image without one
// has its keypoints computed), merged into tracks in the three modes side by
// side (r->track_reports; the options' mode goes into the database), then
// the database (cameras from the known cameras, --camera, EXIF or a guess)
// and COLMAP's verification of pairs.txt. Throws rcm::Error naming a pair
// without a complete match file.
SfmDatabaseIds ImportSfmMatches(const SfmPlan& plan, const ColmapRunner& colmap,
                                const std::string& db_path, SfmResult* r);

// Known cameras: COLMAP's point_triangulator with poses and intrinsics fixed
// (the known-pose model in OUTPUT/known_poses), the model into
// r->model_dir. Throws rcm::Error when it makes no points.
void TriangulateAtKnownCameras(const SfmPlan& plan, const ColmapRunner& colmap,
                               const std::string& db_path, const SfmDatabaseIds& ids,
                               SfmResult* r);

// COLMAP's mapper (again asking for one model when it fails; --camera's
// intrinsics kept fixed), its largest model into r->model_dir. Throws
// rcm::Error when it registers nothing.
void MapWithColmap(const SfmPlan& plan, const ColmapRunner& colmap, const std::string& db_path,
                   SfmResult* r);

}  // namespace rcm
