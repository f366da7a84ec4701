// One query photo placed in a localisation map: rcm localize's work per
// query (localizer.h runs it over the queries, keeps the log and retries at
// full size). The map images to match come from retrieval or are given;
// each pair is matched (map image first, the query second, per-image work
// cached across queries), the matches that land on triangulated keypoints
// are the 2D-3D correspondences, their query points are aligned at the
// photos' own size for RCM, and P3P in LO-RANSAC gives the pose, refined on
// the map images' cameras where the map's poses were given.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "rcm/geometry/absolute_pose.h"
#include "rcm/geometry/pose_refinement.h"
#include "rcm/localization/localization_map.h"
#include "rcm/localization/localization_results.h"
#include "rcm/localization/localizer.h"
#include "rcm/localization/retrieval.h"
#include "rcm/matching/image_set_matcher.h"
#include "rcm/sfm/colmap_model.h"

namespace rcm {

// A photo to localise: from a folder (intrinsics from --camera or EXIF) or
// from hloc's query list (its camera).
struct LocalizationQuery {
  std::string name, path;
  bool has_camera = false;
  ColmapModelCamera camera;
};

// Whether the query points are aligned to the map keypoints' patches
// (LocalizeOptions::refine, "auto" resolved by the method).
bool RefinesQueryPoints(const LocalizeOptions& o);

class QueryLocalizer {
 public:
  // `o`, `map` and `queries` must outlive the localizer; o.matcher is used
  // as it is (its size and weights already resolved).
  QueryLocalizer(const LocalizeOptions& o, const LocalizationMap& map,
                 const std::vector<LocalizationQuery>& queries);
  ~QueryLocalizer();

  // The map images to match query q with, by retrieval (its time in *seconds).
  std::vector<int> Retrieve(int q, double* seconds);

  // Query q matched with the map images `retrieved` and its pose estimated
  // into *r (r->localized false with r->failure when the pose fails; an
  // unreadable photo or a missing camera throws).
  void Localize(int q, const std::vector<int>& retrieved, QueryLocalization* r);

 private:
  // One map image's 2D-2D pairs with the query, rcm's pixels of each photo.
  struct ViewPairs {
    int image;
    std::vector<Point2f> map_points, query_points;
  };

  std::vector<int> Nearest(int q);
  KnownViewRefinementResult RefineOnMapViews(const AbsolutePoseResult& pose,
                                             const std::vector<cv::Point2d>& query_pinhole,
                                             const std::vector<cv::Point3d>& world_points,
                                             const ColmapModelCamera& query_camera,
                                             const PinholeIntrinsics& query_intrinsics,
                                             const std::vector<ViewPairs>& pairs);
  const cv::Mat& MapPhoto(int m);

  const LocalizeOptions& o_;
  const LocalizationMap& map_;
  const std::vector<LocalizationQuery>& queries_;
  std::unique_ptr<ImageSetMatcher> matcher_;
  std::unique_ptr<ImageRetrieval> retrieval_;  // built at the first retrieval
  ImageLru<cv::Mat> map_photos_;
};

}  // namespace rcm
