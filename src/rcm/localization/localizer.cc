#include "rcm/localization/localizer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <set>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "rcm/eval/runner.h"
#include "rcm/io/image.h"
#include "rcm/io/photo_folder.h"
#include "rcm/localization/localization_map.h"
#include "rcm/localization/query_list.h"
#include "rcm/localization/retrieval.h"
#include "rcm/matching/image_set_matcher.h"
#include "rcm/sfm/exif.h"
#include "rcm/sfm/image_folder.h"
#include "rcm/sfm/image_pairs.h"
#include "rcm/sfm/pair_matching.h"
#include "rcm/util/check.h"

namespace rcm {

namespace fs = std::filesystem;
using Json = nlohmann::json;

void LocalizeOptions::Check() const {
  RCM_CHECK(!map.empty(), "no map given");
  RCM_CHECK(!queries.empty(), "no queries given (--queries)");
  RCM_CHECK(!output.empty(), "no output file given (--output)");
  RCM_CHECK(retrieval >= 0, "retrieval must be >= 0 (0: every map image), got ", retrieval);
  retrieval_options.Check();
  RCM_CHECK(snap_radius > 0 && std::isfinite(snap_radius), "snap radius must be > 0, got ",
            snap_radius);
  RCM_CHECK(cache_images >= 1, "cache_images must be >= 1, got ", cache_images);
  RCM_CHECK(retry_images >= 1, "retry_images must be >= 1, got ", retry_images);
  RCM_CHECK(correspondences == "keypoints" || correspondences == "snap",
            "correspondences must be keypoints or snap, got '", correspondences, "'");
  RCM_CHECK(correspondences != "keypoints" || IsRcm(ParseMatcherMethod(method)),
            "correspondences 'keypoints' (given source keypoints) needs method rcm or rcm-lite, "
            "not ", method);
  RCM_CHECK(refine == "auto" || refine == "lk" || refine == "none",
            "refine must be auto, lk or none, got '", refine, "'");
  if (refine != "none") refinement.Check();
  RCM_CHECK(!(resume && overwrite), "--resume and --overwrite exclude each other");
  RCM_CHECK(!match_long_side || *match_long_side >= 0,
            "match_long_side must be >= 0 (0: the photos' own size), got ", *match_long_side);
  RCM_CHECK(matcher.resize_long_side == 0, "set LocalizeOptions::match_long_side, not "
            "matcher.resize_long_side (got ", matcher.resize_long_side, ")");
  ImageSetMatcherOptions set;  // the matcher's options, and what a set matcher does not run
  set.matcher = matcher;
  set.matcher.method = ParseMatcherMethod(method);
  set.cache_images = cache_images;
  set.Check();
  pose.Check();
  RCM_CHECK(pose_refinement == "auto" || pose_refinement == "views" || pose_refinement == "none",
            "pose refinement must be auto, views or none, got '", pose_refinement, "'");
  if (pose_refinement != "none") view_refinement.Check();
  RCM_CHECK(view_pairs == "correspondences" || view_pairs == "matches",
            "view pairs must be correspondences or matches, got '", view_pairs, "'");
}

namespace {

// refine "auto": RCM's query points are fine-stage estimates, refined; a
// detector's are sub-pixel maxima already (SIFT at 640 px on entry-P10:
// median 1.1 cm unrefined, 1.4 cm refined), kept.
bool RefinesQueryPoints(const LocalizeOptions& o) {
  if (o.refine == "auto") return IsRcm(ParseMatcherMethod(o.method));
  return o.refine == "lk";
}

struct Query {
  std::string name, path;
  bool has_camera = false;
  ColmapModelCamera camera;
};

std::vector<Query> ListQueries(const LocalizeOptions& o) {
  std::error_code ec;
  std::vector<Query> queries;
  if (fs::is_directory(o.queries, ec)) {
    RCM_CHECK(o.query_images.empty() || fs::equivalent(o.queries, o.query_images, ec),
              "--query-images is for a query list; --queries ", o.queries, " is a folder");
    for (const std::string& name : ListPhotoFiles(o.queries)) {
      queries.push_back({name, (fs::path(o.queries) / name).string(), false, {}});
    }
    RCM_CHECK(!queries.empty(), "query folder ", o.queries, " holds no photos");
    return queries;
  }
  RCM_CHECK(fs::is_regular_file(o.queries, ec), "queries ", o.queries,
            " is neither a folder of photos nor a query list");
  RCM_CHECK(!o.query_images.empty(), "a query list (", o.queries,
            ") needs --query-images, the folder its names are relative to");
  RCM_CHECK(fs::is_directory(o.query_images, ec), "query image folder ", o.query_images,
            " does not exist");
  for (QueryCamera& q : ReadQueryList(o.queries)) {
    const std::string path = (fs::path(o.query_images) / q.name).string();
    queries.push_back({q.name, path, true, std::move(q.camera)});
  }
  return queries;
}

// Map images paired with each query by the pairs file; throws naming the
// file and line on a malformed line, a query not among the queries, or a map
// image the map lacks.
std::map<std::string, std::vector<int>> ReadLocalizationPairs(const std::string& path,
                                                              const std::vector<Query>& queries,
                                                              const LocalizationMap& map) {
  const PairsFile file = ReadPairsFile(path);
  RCM_CHECK(file.errors.empty(), file.errors.front());
  std::set<std::string> names;
  for (const Query& q : queries) names.insert(q.name);
  std::map<std::string, int> images;
  for (int i = 0; i < static_cast<int>(map.images.size()); ++i) images[map.images[i].name] = i;
  std::map<std::string, std::vector<int>> pairs;
  for (const PairLine& p : file.pairs) {
    RCM_CHECK(names.count(p.name0), "pairs file ", path, " line ", p.line, ": query ", p.name0,
              " is not among the queries");
    const auto it = images.find(p.name1);
    RCM_CHECK(it != images.end(), "pairs file ", path, " line ", p.line, ": map image ", p.name1,
              " is not in the map");
    auto& list = pairs[p.name0];
    if (std::find(list.begin(), list.end(), it->second) == list.end()) list.push_back(it->second);
  }
  return pairs;
}

// Seconds since it was made.
struct Clock {
  std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();
  double Seconds() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
};

class QueryLocalizer {
 public:
  QueryLocalizer(const LocalizeOptions& o, const LocalizationMap& map,
                 const std::vector<Query>& queries)
      : o_(o), map_(map), queries_(queries) {
    std::vector<std::string> paths;
    for (const auto& im : map.images) paths.push_back(im.path);
    for (const auto& q : queries) paths.push_back(q.path);
    ImageSetMatcherOptions so;
    so.matcher = o.matcher;
    so.cache_images = o.cache_images;
    matcher_ = CreateImageSetMatcher(paths, so);
  }

  // The map images to match query q with, by retrieval (its time in *seconds).
  std::vector<int> Retrieve(int q, double* seconds) {
    const Clock start;
    const std::vector<int> nearest = Nearest(q);
    *seconds = start.Seconds();
    return nearest;
  }

  std::vector<int> Nearest(int q) {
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

  void Localize(int q, const std::vector<int>& retrieved, QueryLocalization* r) {
    const Query& query = queries_[q];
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

 private:
  // One map image's 2D-2D pairs with the query, rcm's pixels of each photo.
  struct ViewPairs {
    int image;
    std::vector<Point2f> map_points, query_points;
  };

  // PnP's pose refined on its inliers and on the map images' cameras with
  // the 2D-2D pairs: the refinement chooses its pairs by their epipolar
  // distance.
  KnownViewRefinementResult RefineOnMapViews(const AbsolutePoseResult& pose,
                                             const std::vector<cv::Point2d>& query_pinhole,
                                             const std::vector<cv::Point3d>& world_points,
                                             const ColmapModelCamera& query_camera,
                                             const PinholeIntrinsics& query_intrinsics,
                                             const std::vector<ViewPairs>& pairs) {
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
  const cv::Mat& MapPhoto(int m) {
    if (const cv::Mat* photo = map_photos_.Find(m)) return *photo;
    return map_photos_.Insert(m, ReadGrayImage(map_.images[m].path));
  }

  const LocalizeOptions& o_;
  const LocalizationMap& map_;
  const std::vector<Query>& queries_;
  std::unique_ptr<ImageSetMatcher> matcher_;
  std::unique_ptr<ImageRetrieval> retrieval_;  // built at the first retrieval
  ImageLru<cv::Mat> map_photos_{o_.cache_images};
};

}  // namespace

LocalizeResult Localize(const LocalizeOptions& options) {
  LocalizeOptions o = options;
  o.Check();
  o.matcher.method = ParseMatcherMethod(o.method);
  o.matcher.resize_long_side = o.match_long_side.value_or(
      IsRcm(o.matcher.method) ? kRcmLocalizeLongSide : 0);
  if (TakesWeights(o.matcher.method) && o.matcher.weights.empty()) {
    // Weights that rcm adapt's rule kept for this map, else the shipped ones.
    std::error_code exists_ec;
    const fs::path adapted = AdaptedWeightsPath(o.map, MatcherMethodName(o.matcher.method));
    if (IsRcm(o.matcher.method) && fs::exists(adapted, exists_ec)) {
      o.matcher.weights = adapted.string();
      if (o.progress) {
        *o.progress << "weights: " << o.matcher.weights
                    << " (rcm adapt's, kept by its rule for this map; --weights overrides)\n";
      }
    } else {
      o.matcher.weights = DefaultWeightsPath(o.matcher.method);
    }
  }
  // An rcm sfm output is a map as it is: it records the folder it read.
  if (o.map_images.empty()) {
    o.map_images = MapImageFolder(o.map, "");
    if (o.progress) *o.progress << "map images: " << o.map_images << " (recorded by rcm sfm)\n";
  }
  // Everything is read and checked before a file is written.
  const LocalizationMap map = LoadLocalizationMap(o.map, o.map_images, o.snap_radius);
  if (o.pose_refinement == "auto") o.pose_refinement = map.poses_given ? "views" : "none";
  const std::vector<Query> queries = ListQueries(o);
  std::map<std::string, std::vector<int>> pairs;
  if (!o.pairs.empty()) pairs = ReadLocalizationPairs(o.pairs, queries, map);
  const fs::path out(o.output), log_path(o.output + ".log.jsonl");
  std::error_code ec;
  RCM_CHECK(!fs::is_directory(out, ec), "--output ", o.output,
            " is a folder; it names the results file");
  RCM_CHECK(out.parent_path().empty() || fs::is_directory(out.parent_path(), ec),
            "cannot write --output ", o.output, ": folder ", out.parent_path().string(),
            " does not exist");
  const bool exists = fs::exists(out, ec) || fs::exists(log_path, ec);
  RCM_CHECK(!exists || o.resume || o.overwrite, "--output ", o.output, " (or its log ",
            log_path.string(), ") exists: pass --resume to continue that run or --overwrite "
            "to replace it");
  if (o.overwrite) fs::remove(out, ec), fs::remove(log_path, ec);

  Json settings = MatcherSettingsJson(o.matcher);
  settings["map"] = fs::weakly_canonical(map.model_dir).string();
  settings["pairs"] = o.pairs;
  settings["retrieval"] = o.retrieval;
  if (o.pairs.empty() && o.retrieval > 0) {
    const RetrievalOptions& r = o.retrieval_options;
    settings["retrieval_descriptor"] = {{"descriptor", r.descriptor},
                                        {"clusters", r.clusters},
                                        {"max_features", r.max_features},
                                        {"long_side", r.long_side},
                                        {"max_training_features", r.max_training_features},
                                        {"seed", r.seed}};
  }
  settings["snap_radius"] = o.snap_radius;
  if (o.retry_full_size && o.matcher.resize_long_side > 0) {
    settings["retry_full_size"] = {{"images", o.retry_images}};
  }
  settings["correspondences"] = o.correspondences;
  settings["refine"] = RefinesQueryPoints(o) ? "lk" : "none";
  if (RefinesQueryPoints(o)) {
    settings["refinement"] = {{"window", o.refinement.window},
                              {"pyramid_levels", o.refinement.pyramid_levels},
                              {"max_shift", o.refinement.max_shift},
                              {"max_back_error", o.refinement.max_back_error}};
  }
  settings["camera"] = o.camera;
  settings["pose"] = {{"max_reprojection_error", o.pose.max_reprojection_error},
                      {"min_inliers", o.pose.min_inliers},
                      {"max_iterations", o.pose.max_iterations},
                      {"seed", o.pose.seed}};
  settings["pose_refinement"] = o.pose_refinement;
  if (o.pose_refinement == "views") {
    const KnownViewRefinementOptions& sp = o.view_refinement;
    settings["view_refinement"] = {{"pairs", o.view_pairs},
                                   {"max_error", sp.max_error},
                                   {"loss_scale", sp.loss_scale},
                                   {"min_view_pairs", sp.min_view_pairs},
                                   {"max_iterations", sp.max_iterations}};
  }
  const std::string settings_key = settings.dump();
  ResultsLog log(log_path, o.resume);

  LocalizeResult result;
  result.map_images = static_cast<int>(map.images.size());
  result.map_points = map.points;
  result.log = log_path;
  std::unique_ptr<QueryLocalizer> localizer;
  // retry_full_size: the same at the photos' own size, built at the first retry.
  LocalizeOptions full_size_options = o;
  full_size_options.matcher.resize_long_side = 0;
  const bool retries = o.retry_full_size && o.matcher.resize_long_side > 0;
  std::unique_ptr<QueryLocalizer> full_size;
  Progress progress("localize " + o.method, static_cast<int>(queries.size()), o.progress,
                    "query", "queries");
  for (int q = 0; q < static_cast<int>(queries.size()); ++q) {
    const Query& query = queries[q];
    if (const Json* j = log.Find("localize", o.method, settings_key, query.name)) {
      result.queries.push_back(QueryLocalizationFromJson(query.name, *j));
      progress.Step(!result.queries.back().localized, true);
      continue;
    }
    QueryLocalization r;
    r.name = query.name;
    const auto start = std::chrono::steady_clock::now();
    try {
      if (!localizer) localizer = std::make_unique<QueryLocalizer>(o, map, queries);
      std::vector<int> retrieved;
      if (!o.pairs.empty()) {
        const auto it = pairs.find(query.name);
        RCM_CHECK(it != pairs.end(), "no map image paired with it in ", o.pairs);
        retrieved = it->second;
      } else {
        retrieved = localizer->Retrieve(q, &r.stages.retrieval);
      }
      localizer->Localize(q, retrieved, &r);
      // The pose failed (an unreadable photo or a missing camera throws):
      // once more at full size, unless the photos are no larger.
      const auto larger = [&] {
        const cv::Size size = ReadImageSize(query.path);
        return std::max(size.width, size.height) > o.matcher.resize_long_side;
      };
      if (!r.localized && retries && larger()) {
        if (!full_size) {
          full_size = std::make_unique<QueryLocalizer>(full_size_options, map, queries);
        }
        QueryLocalization again;
        again.name = query.name;
        const std::vector<int> nearest(
            retrieved.begin(),
            retrieved.begin() + std::min<size_t>(retrieved.size(), o.retry_images));
        full_size->Localize(q, nearest, &again);
        again.stages += r.stages;  // the retrieval is the first attempt's alone
        again.zoomed += r.zoomed;
        again.retried_full_size = true;
        again.first_failure = r.failure;
        r = std::move(again);
      }
    } catch (const Error& e) {
      r.localized = false;
      r.failure = e.what();
    } catch (const cv::Exception& e) {
      r.localized = false;
      r.failure = std::string("OpenCV: ") + e.what();
    }
    r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (!r.localized) progress.Warn(query.name + ": not localised: " + r.failure);
    Json record = ToJson(r);
    record["benchmark"] = "localize";
    record["method"] = o.method;
    record["settings"] = settings_key;
    record["pair"] = query.name;
    log.Append(record);
    progress.Step(!r.localized);
    result.queries.push_back(std::move(r));
  }
  progress.Finish();
  for (const auto& r : result.queries) result.localized += r.localized;
  WriteLocalizationResults(out, result.queries);
  return result;
}

}  // namespace rcm
