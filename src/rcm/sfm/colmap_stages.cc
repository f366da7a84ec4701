#include "rcm/sfm/colmap_stages.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <optional>
#include <sstream>

#include "rcm/matching/image_set_matcher.h"
#include "rcm/matching/match_io.h"
#include "rcm/sfm/colmap_database.h"
#include "rcm/sfm/colmap_model.h"
#include "rcm/sfm/exif.h"
#include "rcm/sfm/pair_matching.h"
#include "rcm/sfm/sfm_shards.h"
#include "rcm/sfm/tracks.h"
#include "rcm/util/check.h"

namespace rcm {

namespace fs = std::filesystem;

namespace {

std::vector<double> ParseNumbers(const std::string& s) {
  std::vector<double> v;
  std::stringstream in(s);
  for (std::string part; std::getline(in, part, ',');) {
    char* end = nullptr;
    const double x = std::strtod(part.c_str(), &end);
    RCM_CHECK(end != part.c_str() && *end == 0 && x > 0 && std::isfinite(x), "--camera '", s,
              "': '", part, "' is not a positive number");
    v.push_back(x);
  }
  return v;
}

ColmapCamera MakeCamera(const SfmOptions& o, const cv::Size& size,
                        const std::optional<double>& exif_focal) {
  ColmapCamera c;
  c.width = size.width;
  c.height = size.height;
  const double cx = size.width / 2.0, cy = size.height / 2.0;  // COLMAP: pixel corners at integers
  if (!o.camera.empty()) {
    const auto v = ParseNumbers(o.camera);
    RCM_CHECK(v.size() == 1 || v.size() == 2 || v.size() == 4, "--camera takes f, fx,fy or "
              "fx,fy,cx,cy, got '", o.camera, "'");
    c.model = ColmapCameraModel::kPinhole;
    c.params = {v[0], v.size() >= 2 ? v[1] : v[0], v.size() == 4 ? v[2] : cx,
                v.size() == 4 ? v[3] : cy};
    c.prior_focal_length = true;
  } else if (exif_focal) {
    c.model = ColmapCameraModel::kSimpleRadial;
    c.params = {*exif_focal, cx, cy, 0.0};
    c.prior_focal_length = true;
  } else {
    c.model = ColmapCameraModel::kSimpleRadial;
    c.params = {1.2 * std::max(size.width, size.height), cx, cy, 0.0};
    c.prior_focal_length = false;
  }
  return c;
}

std::vector<std::string> ThreadArgs(const std::string& flag, int threads) {
  if (threads <= 0) return {};
  return {flag, std::to_string(threads)};
}

// The mapper's largest model as text in DIR/sparse; returns its images.
int KeepLargestModel(const ColmapRunner& colmap, const fs::path& mapper, const fs::path& sparse,
                     int* models) {
  std::error_code ec;
  int best = -1;
  fs::path best_dir;
  *models = 0;
  std::vector<fs::path> dirs;
  if (fs::is_directory(mapper, ec)) {
    for (const auto& e : fs::directory_iterator(mapper)) {
      if (e.is_directory() && fs::exists(e.path() / "images.bin")) dirs.push_back(e.path());
    }
  }
  std::sort(dirs.begin(), dirs.end());
  for (const fs::path& dir : dirs) {
    ++*models;
    const fs::path txt = dir.string() + "_txt";
    fs::create_directories(txt);
    colmap.Run("model_converter", {"--input_path", dir.string(), "--output_path", txt.string(),
                                   "--output_type", "TXT"});
    const int n = static_cast<int>(ReadColmapTextModel(txt).images.size());
    if (n > best) best = n, best_dir = txt;
  }
  RCM_CHECK(best > 0, "colmap mapper registered no images (", *models,
            " models); the matches do not connect the images well enough (see ",
            (colmap.log_dir / "mapper.log").string(), ")");
  fs::create_directories(sparse);
  for (const char* f : {"cameras.txt", "images.txt", "points3D.txt"}) {
    fs::copy_file(best_dir / f, sparse / f, fs::copy_options::overwrite_existing);
  }
  return best;
}

// A COLMAP text model of the known cameras without points, its ids those of
// the database (camera i+1 and image ids[i] for image i), for
// point_triangulator.
void WriteKnownPoseModel(const fs::path& dir, const SfmPlan& plan,
                         const std::vector<int64_t>& image_ids,
                         const std::vector<int64_t>& camera_ids) {
  fs::create_directories(dir);
  std::ofstream cameras(dir / "cameras.txt"), images(dir / "images.txt"),
      points(dir / "points3D.txt");
  cameras.precision(17);
  images.precision(17);
  for (size_t i = 0; i < plan.known_cameras.size(); ++i) {
    const GroundTruthCamera& c = plan.known_cameras[i];
    cameras << camera_ids[i] << " PINHOLE " << c.width << " " << c.height << " " << c.fx << " "
            << c.fy << " " << c.cx << " " << c.cy << "\n";
    const auto q = RotationToQuaternion(c.pose.R);
    images << image_ids[i] << " " << q[0] << " " << q[1] << " " << q[2] << " " << q[3] << " "
           << c.pose.t[0] << " " << c.pose.t[1] << " " << c.pose.t[2] << " " << camera_ids[i]
           << " " << plan.images[i] << "\n\n";
  }
  RCM_CHECK(cameras.good() && images.good() && points.good(), "cannot write the known-pose model in ",
            dir.string());
}

}  // namespace

void SfmProgress(const SfmOptions& o, const std::string& line) {
  if (o.progress) *o.progress << "rcm sfm: " << line << std::endl;
}

void MatchWithColmapSift(const SfmPlan& plan, const ColmapRunner& colmap,
                         const std::string& db_path) {
  const SfmOptions& o = plan.options;
  const fs::path out(o.output);
  const std::vector<cv::Size>& sizes = plan.sizes;
  // COLMAP's own pipeline: SIFT extraction and matching on the CPU.
  std::vector<std::string> args = {"--database_path", db_path, "--image_path", o.images,
                                   "--image_list_path", (out / "image_list.txt").string(),
                                   "--ImageReader.single_camera", o.single_camera ? "1" : "0",
                                   "--SiftExtraction.use_gpu", "0"};
  if (!o.camera.empty()) {
    const ColmapCamera c = MakeCamera(o, sizes[0], std::nullopt);
    std::ostringstream p;
    p.precision(17);
    p << c.params[0] << "," << c.params[1] << "," << c.params[2] << "," << c.params[3];
    args.insert(args.end(), {"--ImageReader.camera_model", "PINHOLE",
                             "--ImageReader.camera_params", p.str()});
  }
  const auto t = ThreadArgs("--SiftExtraction.num_threads", o.threads);
  args.insert(args.end(), t.begin(), t.end());
  SfmProgress(o, "colmap feature_extractor (SIFT, CPU)");
  colmap.Run("feature_extractor", args);
  std::vector<std::string> margs = {"--database_path", db_path, "--SiftMatching.use_gpu", "0"};
  const auto mt = ThreadArgs("--SiftMatching.num_threads", o.threads);
  margs.insert(margs.end(), mt.begin(), mt.end());
  if (o.pairs == "exhaustive") {
    SfmProgress(o, "colmap exhaustive_matcher");
    colmap.Run("exhaustive_matcher", margs);
  } else {
    margs.insert(margs.end(), {"--match_list_path", (out / "pairs.txt").string(),
                               "--match_type", "pairs"});
    SfmProgress(o, "colmap matches_importer (SIFT matching of the listed pairs)");
    colmap.Run("matches_importer", margs);
  }
}

SfmDatabaseIds ImportSfmMatches(const SfmPlan& plan, const ColmapRunner& colmap,
                                const std::string& db_path, SfmResult* result) {
  const SfmOptions& o = plan.options;
  SfmResult& r = *result;
  const fs::path out(o.output);
  std::error_code ec;
  const std::vector<std::string>& paths = plan.paths;
  const std::vector<cv::Size>& sizes = plan.sizes;
  const auto& pairs = plan.pairs;
  SfmDatabaseIds db_ids;
  std::vector<int64_t>& ids = db_ids.images;
  std::vector<int64_t>& camera_ids = db_ids.cameras;
  // The pairs' matches from their files, in the plan's order.
  std::vector<PairMatches> raw;
  for (const auto& pair : pairs) {
    const fs::path file = out / kSfmMatchesDir /
                          PairMatchFileName(plan.images[pair.first], plan.images[pair.second]);
    auto kept = ReadCompleteMatchFile(file.string());
    RCM_CHECK(kept.has_value(), "pair ", plan.images[pair.first], " ", plan.images[pair.second],
              " has no complete match file ", file.string(), "; pass --resume to match it");
    raw.push_back({pair, std::move(kept->matches)});
  }
  // 4. Tracks: the three modes side by side, the chosen one for COLMAP.
  // Each image's detected keypoints: from its file, or computed here.
  std::vector<std::vector<Point2f>> detected(paths.size());
  std::unique_ptr<ImageSetMatcher> local;
  for (int i = 0; i < static_cast<int>(paths.size()); ++i) {
    const fs::path file = out / kSfmKeypointsDir / SfmKeypointFileName(plan.images[i]);
    if (fs::is_regular_file(file, ec)) {
      try {
        detected[i] = ReadKeypoints(file.string());
        continue;
      } catch (const Error&) {
        // Unreadable: computed again below.
      }
    }
    if (!local) {
      ImageSetMatcherOptions so;
      so.matcher = o.matcher;
      so.cache_images = 1;
      local = CreateImageSetMatcher(paths, so);
    }
    detected[i] = local->Keypoints(i);
  }
  TrackGraph chosen;
  for (TrackMerging mode : {TrackMerging::kNone, TrackMerging::kQuantize, TrackMerging::kSnap}) {
    TrackOptions t = o.tracks;
    t.merging = mode;
    TrackGraph g = BuildTracks(detected, raw, t);
    r.track_reports.push_back({mode, g.raw_matches, g.kept_matches, g.tracks, g.track_length_mean});
    char line[160];
    std::snprintf(line, sizeof(line),
                  "tracks, %-8s: %lld matches, %.1f%% kept one-to-one, %lld tracks of mean "
                  "length %.3f images%s",
                  TrackMergingName(mode).c_str(), static_cast<long long>(g.raw_matches),
                  100.0 * g.kept_share(), static_cast<long long>(g.tracks), g.track_length_mean,
                  mode == o.tracks.merging ? " (used)" : "");
    SfmProgress(o, line);
    if (mode == o.tracks.merging) chosen = std::move(g);
  }
  // 5. The database.
  ColmapDatabase db = ColmapDatabase::Create(db_path);
  db.Begin();
  ids.assign(paths.size(), 0);
  int64_t shared_camera = -1;
  for (size_t i = 0; i < paths.size(); ++i) {
    if (!plan.known_cameras.empty()) {
      // Known cameras: each image its own, as given.
      const GroundTruthCamera& k = plan.known_cameras[i];
      ColmapCamera c;
      c.model = ColmapCameraModel::kPinhole;
      c.width = k.width;
      c.height = k.height;
      c.params = {k.fx, k.fy, k.cx, k.cy};
      c.prior_focal_length = true;
      camera_ids.push_back(db.AddCamera(c));
      ids[i] = db.AddImage(plan.images[i], camera_ids.back());
      db.SetKeypoints(ids[i], chosen.keypoints[i]);
      continue;
    }
    const auto exif = ExifFocalLengthPixels(paths[i], sizes[i].width, sizes[i].height);
    if (!o.single_camera || shared_camera < 0) {
      const int64_t cam = db.AddCamera(MakeCamera(o, sizes[i], exif));
      if (o.single_camera) shared_camera = cam;
      ids[i] = db.AddImage(plan.images[i], cam);
    } else {
      ids[i] = db.AddImage(plan.images[i], shared_camera);
    }
    db.SetKeypoints(ids[i], chosen.keypoints[i]);
  }
  for (size_t p = 0; p < pairs.size(); ++p) {
    db.SetMatches(ids[pairs[p].first], ids[pairs[p].second], chosen.matches[p]);
  }
  db.Commit();
  std::vector<std::string> vargs = {"--database_path", db_path, "--match_list_path",
                                    (out / "pairs.txt").string(), "--match_type", "pairs",
                                    "--SiftMatching.use_gpu", "0"};
  const auto vt = ThreadArgs("--SiftMatching.num_threads", o.threads);
  vargs.insert(vargs.end(), vt.begin(), vt.end());
  SfmProgress(o, "colmap matches_importer (geometric verification of " + std::to_string(pairs.size()) +
             " pairs)");
  colmap.Run("matches_importer", vargs);
  return db_ids;
}

void TriangulateAtKnownCameras(const SfmPlan& plan, const ColmapRunner& colmap,
                               const std::string& db_path, const SfmDatabaseIds& db_ids,
                               SfmResult* result) {
  const SfmOptions& o = plan.options;
  SfmResult& r = *result;
  const fs::path out(o.output);
  const std::vector<int64_t>& ids = db_ids.images;
  const std::vector<int64_t>& camera_ids = db_ids.cameras;
  // Known poses: points triangulated with the cameras fixed.
  const fs::path input = out / kSfmKnownPosesDir;
  WriteKnownPoseModel(input, plan, ids, camera_ids);
  SfmProgress(o, std::to_string(r.verified_matches) +
             " verified matches; colmap point_triangulator (poses and intrinsics fixed)");
  fs::create_directories(out / "mapper" / "0");
  std::vector<std::string> args = {"--database_path", db_path, "--image_path", o.images,
                                   "--input_path", input.string(), "--output_path",
                                   (out / "mapper" / "0").string(),
                                   "--Mapper.ba_refine_focal_length", "0",
                                   "--Mapper.ba_refine_principal_point", "0",
                                   "--Mapper.ba_refine_extra_params", "0"};
  const auto t = ThreadArgs("--Mapper.num_threads", o.threads);
  args.insert(args.end(), t.begin(), t.end());
  colmap.Run("point_triangulator", args);
  r.model_dir = out / "sparse";
  r.registered = KeepLargestModel(colmap, out / "mapper", r.model_dir, &r.models);
  const int points = static_cast<int>(ReadColmapTextModel(r.model_dir).points.size());
  RCM_CHECK(points > 0, "colmap point_triangulator made no points from ", r.verified_matches,
            " verified matches (see ", (out / "logs" / "point_triangulator.log").string(), ")");
  SfmProgress(o, std::to_string(points) + " points triangulated at the " +
             std::to_string(r.registered) + " known cameras; model in " +
             r.model_dir.string());
}

void MapWithColmap(const SfmPlan& plan, const ColmapRunner& colmap, const std::string& db_path,
                   SfmResult* result) {
  const SfmOptions& o = plan.options;
  SfmResult& r = *result;
  const fs::path out(o.output);
  std::error_code ec;
  SfmProgress(o, std::to_string(r.verified_matches) + " verified matches; colmap mapper");
  std::vector<std::string> args = {"--database_path", db_path, "--image_path", o.images,
                                   "--output_path", (out / "mapper").string()};
  if (!o.camera.empty()) {
    // Known intrinsics stay as given: on few views the mapper's refinement
    // can drift (entry-P10's even views: fy 922 -> 851, rotations 3.4 deg off).
    args.insert(args.end(), {"--Mapper.ba_refine_focal_length", "0",
                             "--Mapper.ba_refine_principal_point", "0",
                             "--Mapper.ba_refine_extra_params", "0"});
  }
  const auto t = ThreadArgs("--Mapper.num_threads", o.threads);
  args.insert(args.end(), t.begin(), t.end());
  fs::create_directories(out / "mapper");
  try {
    colmap.Run("mapper", args);
  } catch (const Error&) {
    // COLMAP 3.8 looking for several models can discard the one it made and
    // then fail for want of a second initial pair (entry-P10 without view 8,
    // RCM at 640 px: 8 of 9 views registered, then "No good initial image
    // pair found" and no model). One model is what rcm sfm keeps: ask for one.
    fs::remove_all(out / "mapper", ec);
    fs::create_directories(out / "mapper");
    std::vector<std::string> single = args;
    single.insert(single.end(), {"--Mapper.multiple_models", "0"});
    SfmProgress(o, "colmap mapper made no model; again with --Mapper.multiple_models 0");
    try {
      colmap.Run("mapper", single);
    } catch (const Error& e) {
      // COLMAP's mapper exits 1 when it finds no initial pair: say what that means.
      RCM_CHECK(!fs::is_empty(out / "mapper", ec), "colmap mapper registered no images: no "
                "image pair had enough verified matches to start a model (", r.verified_matches,
                " verified matches over ", r.pairs, " pairs). ", e.what());
      throw;
    }
  }
  r.model_dir = out / "sparse";
  r.registered = KeepLargestModel(colmap, out / "mapper", r.model_dir, &r.models);
  SfmProgress(o, std::to_string(r.registered) + " of " + std::to_string(plan.images.size()) +
             " images registered; model in " + r.model_dir.string());
}

}  // namespace rcm
