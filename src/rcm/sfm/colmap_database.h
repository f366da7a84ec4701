// A COLMAP 3.8 database (SQLite) written from rcm's matches: cameras, images,
// keypoints and raw matches, for COLMAP's own geometric verification
// (`colmap matches_importer --match_type pairs`, which verifies the pairs that
// already have matches) and `colmap mapper`. The schema is COLMAP 3.8's.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "rcm/matching/matches.h"

struct sqlite3;

namespace rcm {

// COLMAP camera models used here (ids of colmap/base/camera_models.h).
enum class ColmapCameraModel { kSimplePinhole = 0, kPinhole = 1, kSimpleRadial = 2 };

struct ColmapCamera {
  ColmapCameraModel model = ColmapCameraModel::kSimpleRadial;
  int width = 0, height = 0;
  // SIMPLE_PINHOLE: f, cx, cy; PINHOLE: fx, fy, cx, cy; SIMPLE_RADIAL: f, cx, cy, k.
  std::vector<double> params;
  // Whether the focal length is a prior to trust (EXIF or given), as COLMAP's flag.
  bool prior_focal_length = false;
};

// COLMAP's pair id of images id1, id2 (1-based, any order).
int64_t ColmapPairId(int64_t id1, int64_t id2);

class ColmapDatabase {
 public:
  // Creates a new database at `path` with COLMAP 3.8's tables; refuses an
  // existing file (rcm::Error naming it).
  static ColmapDatabase Create(const std::string& path);
  // Opens an existing database (reading the verified geometries, tests).
  static ColmapDatabase Open(const std::string& path);
  ColmapDatabase(ColmapDatabase&& other) noexcept;
  ~ColmapDatabase();

  int64_t AddCamera(const ColmapCamera& camera);
  int64_t AddImage(const std::string& name, int64_t camera_id);
  // Keypoints in rcm's pixels (centre of the top-left pixel at (0, 0)); stored
  // in COLMAP's (that centre at (0.5, 0.5)) as rows × 2 float32.
  void SetKeypoints(int64_t image_id, const std::vector<Point2f>& keypoints);
  // Raw matches of a pair as keypoint index pairs (rows × 2 uint32).
  void SetMatches(int64_t image_id1, int64_t image_id2,
                  const std::vector<std::array<uint32_t, 2>>& matches);

  // Counts, for tests and reports.
  int64_t Count(const std::string& table) const;
  // The inlier matches COLMAP's verification kept, in all pairs.
  int64_t VerifiedMatches() const;

  void Begin();
  void Commit();

 private:
  ColmapDatabase(sqlite3* db, std::string path);
  void Exec(const std::string& sql) const;
  sqlite3* db_ = nullptr;
  std::string path_;
};

}  // namespace rcm
