#include "rcm/localization/query_localizer.h"

#include <algorithm>
#include <chrono>

#include "rcm/io/image.h"
#include "rcm/localization/query_list.h"
#include "rcm/matching/match_refinement.h"
#include "rcm/sfm/exif.h"
#include "rcm/util/check.h"

namespace rcm {

namespace {

// Seconds since it was made.
struct Clock {
  std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();
  double Seconds() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
};

}  // namespace

// refine "auto": RCM's query points are fine-stage estimates, refined; a
// detector's are sub-pixel maxima already (SIFT at 640 px on entry-P10:
// median 1.1 cm unrefined, 1.4 cm refined), kept.
bool RefinesQueryPoints(const LocalizeOptions& o) {
  if (o.refine == "auto") return IsRcm(ParseMatcherMethod(o.method));
  return o.refine == "lk";
}

QueryLocalizer::QueryLocalizer(const LocalizeOptions& o, const LocalizationMap& map,
                               const std::vector<LocalizationQuery>& queries)
    : o_(o), map_(map), queries_(queries), map_photos_(o.cache_images) {
  std::vector<std::string> paths;
  for (const auto& im : map.images) paths.push_back(im.path);
  for (const auto& q : queries) paths.push_back(q.path);
  ImageSetMatcherOptions so;
  so.matcher = o.matcher;
  so.cache_images = o.cache_images;
  matcher_ = CreateImageSetMatcher(paths, so);
}

QueryLocalizer::~QueryLocalizer() = default;

std::vector<int> QueryLocalizer::Retrieve(int q, double* seconds) {
  const Clock start;
  const std::vector<int> nearest = Nearest(q);
  *seconds = start.Seconds();
  return nearest;
}

std::vector<int> QueryLocalizer::Nearest(int q) {
  const int n = static_cast<int>(map_.images.size());
  if (o_.retrieval == 0 || o_.retrieval >= n) {
    std::vector<int> all(n);
    for (int i = 0; i < n; ++i) all[i] = i;
    return all;
  }
  if (!retrieval_) {
    std::vector<RetrievalFeatures> features;
    for (int m = 0; m < static_cast<int>(map_.images.size()); ++m) {
      features.push_back(ComputeRetrievalFeatures(MapPhoto(m), o_.retrieval_options));
    }
    retrieval_ = std::make_unique<ImageRetrieval>(features, o_.retrieval_options);
  }
  return retrieval_->Nearest(
      ComputeRetrievalFeatures(ReadGrayImage(queries_[q].path), o_.retrieval_options),
      o_.retrieval);
}

void QueryLocalizer::Localize(int q, const std::vector<int>& retrieved, QueryLocalization* r) {
  const LocalizationQuery& query = queries_[q];
  const int qi = static_cast<int>(map_.images.size()) + q;
  // The query's camera: the list's, --camera, or EXIF.
  ColmapModelCamera camera = query.camera;
  if (!query.has_camera) {
    const cv::Size size = ReadImageSize(query.path);
    if (!o_.camera.empty()) {
      camera = PinholeCameraFromSpec(o_.camera, size);
    } else {
      const auto f = ExifFocalLengthPixels(query.path, size.width, size.height);
      RCM_CHECK(f.has_value(), "no intrinsics: the photo has no EXIF focal length; pass "
                "--camera or a query list");
      camera = PinholeCameraFromSpec(std::to_string(*f), size);
    }
  } else {
    const cv::Size size = ReadImageSize(query.path);
    RCM_CHECK(size.width == camera.width && size.height == camera.height, "the photo is ",
              size.width, "x", size.height, " but the query list says ", camera.width, "x",
              camera.height);
  }
  std::vector<Point2f> image_points;
  std::vector<cv::Point3d> world_points;
  // With the refinement on the map's cameras: per map image, its 2D-2D
  // pairs (map point, query point), the correspondences' and with
  // view_pairs "matches" every other match's too.
  const bool on_views = o_.pose_refinement == "views";
  std::vector<ViewPairs> view_pairs;
  const bool refine = RefinesQueryPoints(o_);
  cv::Mat query_image;
  if (refine) query_image = ReadGrayImage(query.path);
  for (const int m : retrieved) {
    r->retrieved.push_back(map_.images[m].name);
    // Given keypoints: each match's map point is one of them (up to the
    // pixel conversions' rounding), found within a hundredth of a pixel.
    const bool given = o_.correspondences == "keypoints";
    // The per-image work first (a cache hit when done), so that the
    // matching's time is the pair's alone.
    const Clock extraction;
    matcher_->Size(qi);
    matcher_->Size(m);
    r->stages.extraction += extraction.Seconds();
    const Clock matching;
    const Matches matches =
        given ? matcher_->MatchWithSourceKeypoints(m, qi, map_.images[m].keypoints)
              : matcher_->Match(m, qi);
    r->stages.matching += matching.Seconds();
    if (matches.zoom != 1.0) ++r->zoomed;
    const double radius = given ? 0.01 : o_.snap_radius;
    r->matches += static_cast<int64_t>(matches.size());
    std::vector<Point2f> keypoints;  // the map point of each correspondence
    std::vector<Point2f> others0, others1;  // the matches without a 3-D point
    const size_t first = image_points.size();
    for (size_t k = 0; k < matches.size(); ++k) {
      const int p = NearestPoint(map_.images[m], matches.points0[k], radius);
      if (p < 0) {
        if (on_views && o_.view_pairs == "matches") {
          others0.push_back(matches.points0[k]);
          others1.push_back(matches.points1[k]);
        }
        continue;
      }
      if (refine) {
        // The match moved by the snap, so that the query point starts where
        // the keypoint (not the matched point) would be.
        const Point2f& kp = map_.images[m].keypoints[p];
        keypoints.push_back(kp);
        image_points.push_back({matches.points1[k].x + (kp.x - matches.points0[k].x),
                                matches.points1[k].y + (kp.y - matches.points0[k].y)});
      } else {
        keypoints.push_back(matches.points0[k]);
        image_points.push_back(matches.points1[k]);
      }
      const Vec3& X = map_.images[m].points[p];
      world_points.emplace_back(X[0], X[1], X[2]);
    }
    const size_t n = keypoints.size();
    if (refine && n + others0.size() > 0) {
      // One alignment (one pair of pyramids) for the correspondences and
      // the other matches: each point is aligned on its own.
      std::vector<Point2f> points0 = keypoints, start(image_points.begin() + first,
                                                      image_points.end());
      points0.insert(points0.end(), others0.begin(), others0.end());
      start.insert(start.end(), others1.begin(), others1.end());
      const Clock alignment;
      const MatchRefinementResult refined =
          RefineMatches(MapPhoto(m), query_image, points0, start, o_.refinement);
      r->stages.alignment += alignment.Seconds();
      std::copy(refined.points1.begin(), refined.points1.begin() + n,
                image_points.begin() + first);
      others1.assign(refined.points1.begin() + n, refined.points1.end());
      r->refined += std::count(refined.refined.begin(), refined.refined.begin() + n, true);
    }
    if (!on_views) continue;
    ViewPairs vp{m, keypoints, {image_points.begin() + first, image_points.end()}};
    vp.map_points.insert(vp.map_points.end(), others0.begin(), others0.end());
    vp.query_points.insert(vp.query_points.end(), others1.begin(), others1.end());
    view_pairs.push_back(std::move(vp));
  }
  r->correspondences = static_cast<int64_t>(image_points.size());
  const Clock pose_start;
  const auto pose_done = [&] { r->stages.pose = pose_start.Seconds(); };
  PinholeIntrinsics k;
  const std::vector<cv::Point2d> pinhole = UndistortToPinhole(camera, image_points, &k);
  const AbsolutePoseResult pose = EstimateAbsolutePose(pinhole, world_points, k, o_.pose);
  r->inliers = pose.num_inliers;
  if (!pose.success) {
    pose_done();
    r->failure = pose.failure;
    return;
  }
  r->localized = true;
  cv::Matx33d R = pose.R;
  cv::Vec3d t = pose.t;
  if (on_views) {
    const KnownViewRefinementResult refined =
        RefineOnMapViews(pose, pinhole, world_points, camera, k, view_pairs);
    if (refined.success) {
      R = refined.R, t = refined.t;
      r->refinement_views = refined.views;
      r->refinement_pairs = refined.pairs;
    }
  }
  pose_done();
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) r->pose.R[i][j] = R(i, j);
    r->pose.t[i] = t[i];
  }
}


// PnP's pose refined on its inliers and on the map images' cameras with
// the 2D-2D pairs: the refinement chooses its pairs by their epipolar
// distance.
KnownViewRefinementResult QueryLocalizer::RefineOnMapViews(
  const AbsolutePoseResult& pose, const std::vector<cv::Point2d>& query_pinhole,
  const std::vector<cv::Point3d>& world_points, const ColmapModelCamera& query_camera,
  const PinholeIntrinsics& query_intrinsics, const std::vector<ViewPairs>& pairs) {
  std::vector<cv::Point2d> x;
  std::vector<cv::Point3d> X;
  for (size_t i = 0; i < query_pinhole.size(); ++i) {
    if (pose.inliers[i]) x.push_back(query_pinhole[i]), X.push_back(world_points[i]);
  }
  std::vector<KnownView> views;
  for (const ViewPairs& vp : pairs) {
    if (vp.map_points.empty()) continue;
    const LocalizationMapImage& im = map_.images[vp.image];
    KnownView v;
    v.view_points = UndistortToPinhole(im.camera, vp.map_points, &v.intrinsics);
    PinholeIntrinsics k;
    v.query_points = UndistortToPinhole(query_camera, vp.query_points, &k);
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b) v.R(a, b) = im.pose.R[a][b];
      v.t[a] = im.pose.t[a];
    }
    views.push_back(std::move(v));
  }
  return RefinePoseWithKnownViews(pose.R, pose.t, query_intrinsics, x, X, views,
                                  o_.view_refinement);
}

// Map image m's grey photo, decoded once while it stays among the
// cache_images most recently used (retrieval and refinement read them).
const cv::Mat& QueryLocalizer::MapPhoto(int m) {
  if (const cv::Mat* photo = map_photos_.Find(m)) return *photo;
  return map_photos_.Insert(m, ReadGrayImage(map_.images[m].path));
}

}  // namespace rcm
