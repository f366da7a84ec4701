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
#include "rcm/localization/query_localizer.h"
#include "rcm/localization/retrieval.h"
#include "rcm/matching/image_set_matcher.h"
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

std::vector<LocalizationQuery> ListQueries(const LocalizeOptions& o) {
  std::error_code ec;
  std::vector<LocalizationQuery> queries;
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
                                                              const std::vector<LocalizationQuery>& queries,
                                                              const LocalizationMap& map) {
  const PairsFile file = ReadPairsFile(path);
  RCM_CHECK(file.errors.empty(), file.errors.front());
  std::set<std::string> names;
  for (const LocalizationQuery& q : queries) names.insert(q.name);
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
  LocalizationMap map = LoadLocalizationMap(o.map, o.map_images, o.snap_radius);
  if (!o.exclude_map_images.empty()) RemoveMapImages(map, o.exclude_map_images);
  if (o.pose_refinement == "auto") o.pose_refinement = map.poses_given ? "views" : "none";
  const std::vector<LocalizationQuery> queries = ListQueries(o);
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
  if (!o.exclude_map_images.empty()) settings["exclude_map_images"] = o.exclude_map_images;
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
    const LocalizationQuery& query = queries[q];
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
