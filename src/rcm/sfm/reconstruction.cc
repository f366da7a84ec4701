#include "rcm/sfm/reconstruction.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "rcm/eval/runner.h"
#include "rcm/io/image.h"
#include "rcm/matching/match_io.h"
#include "rcm/io/photo_folder.h"
#include "rcm/matching/image_set_matcher.h"
#include "rcm/sfm/colmap_model.h"
#include "rcm/sfm/colmap_runner.h"
#include "rcm/sfm/exif.h"
#include "rcm/sfm/image_folder.h"
#include "rcm/sfm/image_pairs.h"
#include "rcm/sfm/pair_matching.h"
#include "rcm/sfm/sfm_shards.h"
#include "rcm/util/check.h"

namespace rcm {

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;

namespace {

// What rcm sfm writes into its output folder (and --overwrite removes).
const char* const kOutputs[] = {"database.db",    "matches",  "keypoints", "mapper", "sparse",
                                "logs",           "pairs.txt", "image_list.txt", "run.json",
                                "failed.txt",     kSfmKnownPosesDir, kSfmImageFolderFile};

bool IsColmapSift(const SfmOptions& o) { return o.method == "colmap-sift"; }

void Say(const SfmOptions& o, const std::string& line) {
  if (o.progress) *o.progress << "rcm sfm: " << line << std::endl;
}

// The settings a resumed run must share with the matches on disk.
Json Settings(const SfmOptions& o, const std::vector<std::string>& images) {
  Json j;
  j["method"] = o.method;
  if (!IsColmapSift(o)) j.update(MatcherSettingsJson(o.matcher));
  j["images"] = images;
  return j;
}

void PrepareOutput(const SfmOptions& o, const Json& settings) {
  RunFolderOptions folder;
  folder.tool = "rcm sfm";
  folder.resume = o.resume;
  folder.overwrite = o.overwrite;
  folder.settings_named = "method, weights, matcher options or images";
  folder.in_use_advice =
      "pass --overwrite to replace what rcm sfm wrote there, or --resume to continue its run";
  PrepareRunFolder(o.output, settings, folder, [](const fs::path& out) {
    std::error_code ec;
    for (const char* name : kOutputs) fs::remove_all(out / name, ec);
  });
  const fs::path out(o.output);
  std::error_code ec;
  fs::create_directories(out / kSfmMatchesDir);
  fs::create_directories(out / kSfmKeypointsDir);
  fs::create_directories(out / "logs");
  for (const char* stale : {"database.db", "mapper", "sparse", kSfmKnownPosesDir}) fs::remove_all(out / stale, ec);
}

// COLMAP, logging into OUTPUT/logs; throws rcm::Error when it is missing.
ColmapRunner Colmap(const SfmOptions& o) {
  ColmapRunner colmap;
  colmap.executable = o.colmap;
  colmap.log_dir = fs::path(o.output) / "logs";
  RCM_CHECK(colmap.Available(), "COLMAP executable '", o.colmap,
            "' not found (Debian: apt install colmap; or pass --colmap PATH)");
  return colmap;
}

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

void WriteLines(const fs::path& path, const std::vector<std::string>& lines) {
  std::ofstream out(path);
  for (const auto& l : lines) out << l << "\n";
  RCM_CHECK(out.good(), "cannot write ", path.string());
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

// Each planned image's camera in the known cameras at `path`, by its name
// relative to the image folder or else its file name; throws rcm::Error
// naming the first image missing (with the count) or of another size.
std::vector<GroundTruthCamera> KnownCamerasOf(const SfmPlan& plan, const std::string& path) {
  const std::vector<GroundTruthCamera> all = ReadKnownCameras(path);
  std::map<std::string, const GroundTruthCamera*> by_name, by_file;
  for (const auto& c : all) {
    by_name[c.name] = &c;
    by_file[fs::path(c.name).filename().string()] = &c;
  }
  std::vector<GroundTruthCamera> known;
  std::vector<std::string> missing;
  for (size_t i = 0; i < plan.images.size(); ++i) {
    const std::string& name = plan.images[i];
    const GroundTruthCamera* found = nullptr;
    if (const auto it = by_name.find(name); it != by_name.end()) {
      found = it->second;
    } else if (const auto f = by_file.find(fs::path(name).filename().string()); f != by_file.end()) {
      found = f->second;
    }
    if (found == nullptr) {
      missing.push_back(name);
      continue;
    }
    const GroundTruthCamera& c = *found;
    RCM_CHECK(c.width == plan.sizes[i].width && c.height == plan.sizes[i].height, "--poses ", path,
              ": camera ", c.name, " is ", c.width, "x", c.height, " but image ", name, " is ",
              plan.sizes[i].width, "x", plan.sizes[i].height);
    known.push_back(c);
  }
  RCM_CHECK(missing.empty(), "--poses ", path, " has no camera for ", missing.size(), " of ",
            plan.images.size(), " images, first ", missing.empty() ? "" : missing[0]);
  return known;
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

void SfmOptions::Check() const {
  RCM_CHECK(!images.empty(), "no image folder given");
  RCM_CHECK(!output.empty(), "no output folder given");
  static const std::vector<std::string> methods = {"rcm",   "rcm-lite", "sift",    "orb",
                                                   "akaze", "alike-n",  "alike-l", "colmap-sift"};
  RCM_CHECK(std::find(methods.begin(), methods.end(), method) != methods.end(), "unknown method '",
            method, "' (rcm, rcm-lite, sift, orb, akaze, alike-n, alike-l or colmap-sift)");
  RCM_CHECK(!(resume && overwrite), "--resume and --overwrite exclude each other");
  RCM_CHECK(cache_images >= 1, "cache_images must be >= 1, got ", cache_images);
  RCM_CHECK(threads >= 0, "threads must be >= 0, got ", threads);
  tracks.Check();
  RCM_CHECK(poses.empty() || !IsColmapSift(*this), "--poses works with rcm's matchers (rcm, "
            "rcm-lite, sift, orb, akaze, alike-n, alike-l), not colmap-sift");
  RCM_CHECK(poses.empty() || camera.empty(),
            "--poses gives each image its intrinsics; --camera cannot be given with it");
  if (!IsColmapSift(*this)) {
    ImageSetMatcherOptions set;  // the matcher's options, and what a set matcher does not run
    set.matcher = matcher;
    set.matcher.method = ParseMatcherMethod(method);
    set.cache_images = cache_images;
    set.Check();
  }
}

SfmPlan PlanSfm(const SfmOptions& options) {
  SfmPlan plan;
  SfmOptions& o = plan.options;
  o = options;
  o.Check();
  std::error_code ec;
  RCM_CHECK(fs::is_directory(o.images, ec), "image folder ", o.images, " does not exist");
  RCM_CHECK(!fs::exists(o.output, ec) ||
                fs::weakly_canonical(o.output) != fs::weakly_canonical(o.images),
            "the output folder must not be the image folder");
  // 1. Images: unreadable ones are skipped and reported.
  for (const std::string& name : ListPhotoFiles(o.images)) {
    const std::string path = (fs::path(o.images) / name).string();
    try {
      const cv::Mat image = ReadGrayImage(path);
      plan.images.push_back(name);
      plan.paths.push_back(path);
      plan.sizes.push_back(image.size());
    } catch (const Error& e) {
      plan.skipped.push_back(name + ": " + e.what());
      Say(o, "skipping unreadable image " + name + " (" + e.what() + ")");
    }
  }
  RCM_CHECK(plan.images.size() >= 2, "fewer than two readable images in ", o.images, " (",
            plan.images.size(), " readable, ", plan.skipped.size(), " skipped)");
  if (!o.poses.empty()) plan.known_cameras = KnownCamerasOf(plan, o.poses);
  // 2. Pairs.
  plan.pairs = SelectImagePairs(plan.images, o.pairs);
  if (!IsColmapSift(o)) {
    o.matcher.method = ParseMatcherMethod(o.method);
    if (TakesWeights(o.matcher.method) && o.matcher.weights.empty()) {
      o.matcher.weights = DefaultWeightsPath(o.matcher.method);
    }
  }
  PrepareOutput(o, Settings(o, plan.images));
  WriteSfmImageFolder(o.output, o.images);  // rcm localize OUTPUT finds the images by it
  Colmap(o);  // before any matching: hours of it would be lost at the end
  const fs::path out(o.output);
  {
    std::vector<std::string> lines;
    for (const auto& [a, b] : plan.pairs) lines.push_back(plan.images[a] + " " + plan.images[b]);
    WriteLines(out / "pairs.txt", lines);
    WriteLines(out / "image_list.txt", plan.images);
  }
  if (o.single_camera && o.poses.empty()) {
    for (const auto& s : plan.sizes) {
      RCM_CHECK(s == plan.sizes[0], "images of different sizes (", plan.sizes[0].width, "x",
                plan.sizes[0].height, " and ", s.width, "x", s.height,
                ") cannot share one camera; pass --camera-per-image");
    }
  }
  if (!IsColmapSift(o)) {
    for (int p = 0; p < static_cast<int>(plan.pairs.size()); ++p) {
      const auto& [a, b] = plan.pairs[p];
      const fs::path file = out / kSfmMatchesDir / PairMatchFileName(plan.images[a], plan.images[b]);
      if (!(o.resume && ReadCompleteMatchFile(file.string()))) plan.todo.push_back(p);
    }
  }
  return plan;
}

SfmResult RunSfm(const SfmOptions& options) {
  const SfmPlan plan = PlanSfm(options);
  SfmMatchingReport matching;
  if (!plan.todo.empty()) {
    // 3. Matching in this process: one shard of every pair left, each file
    // stored as it is made so that an interrupted run keeps what it matched.
    const SfmOptions& o = plan.options;
    ImageSetMatcherOptions so;
    so.matcher = o.matcher;
    so.cache_images = o.cache_images;
    auto matcher = CreateImageSetMatcher(plan.paths, so);
    SfmShard shard;
    for (const int p : plan.todo) shard.pairs.push_back(plan.pairs[p]);
    // Matched in an order that reuses the cached images (the files are the
    // same in any order); the database keeps the plan's.
    shard.pairs = OrderPairsForCache(shard.pairs, o.cache_images);
    Progress progress("sfm " + o.method, static_cast<int>(plan.pairs.size()), o.progress);
    for (size_t i = plan.todo.size(); i < plan.pairs.size(); ++i) progress.Step(false, true);
    const auto sink = [&](const SfmShardFile& file) {
      StoreSfmShardFiles(o.output, {file});
      if (fs::path(file.path).parent_path() == kSfmMatchesDir) progress.Step(false);
    };
    SfmShardResult r = MatchSfmShard(shard, plan.images, o.method, *matcher, sink);
    for (const std::string& e : r.errors) {
      progress.Warn(e);
      progress.Step(true);
    }
    progress.Finish();
    matching.pairs_matched = r.pairs_matched;
    matching.seconds = r.seconds;
    matching.extractions = r.stats.extractions;
    matching.zoomed = r.stats.zoomed;
    matching.errors = std::move(r.errors);
  }
  return FinishSfm(plan, matching);
}

SfmResult FinishSfm(const SfmPlan& plan, const SfmMatchingReport& matching) {
  const SfmOptions& o = plan.options;
  SfmResult r;
  r.images = plan.images;
  r.skipped = plan.skipped;
  r.pairs = static_cast<int>(plan.pairs.size());
  r.pairs_matched = matching.pairs_matched;
  r.pairs_resumed = static_cast<int>(plan.pairs.size() - plan.todo.size());
  r.matching_seconds = matching.seconds;
  r.extractions = matching.extractions;
  r.zoomed = matching.zoomed;
  const fs::path out(o.output);
  std::error_code ec;
  if (!matching.errors.empty()) {
    std::ofstream failed(out / "failed.txt");
    for (const std::string& e : matching.errors) failed << e << "\n";
    RCM_THROW(matching.errors.size(), " of ", plan.todo.size(), " pairs failed to match (listed in ",
              (out / "failed.txt").string(), "); first: ", matching.errors[0],
              ". The other pairs' matches are kept: fix the input and pass --resume");
  }
  fs::remove(out / "failed.txt", ec);
  const std::vector<std::string>& paths = plan.paths;
  const std::vector<cv::Size>& sizes = plan.sizes;
  const auto& pairs = plan.pairs;
  const ColmapRunner colmap = Colmap(o);
  const std::string db_path = (out / "database.db").string();
  fs::remove(db_path, ec);
  std::vector<int64_t> ids, camera_ids;  // database ids of the images and, when known, cameras
  if (IsColmapSift(o)) {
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
    Say(o, "colmap feature_extractor (SIFT, CPU)");
    colmap.Run("feature_extractor", args);
    std::vector<std::string> margs = {"--database_path", db_path, "--SiftMatching.use_gpu", "0"};
    const auto mt = ThreadArgs("--SiftMatching.num_threads", o.threads);
    margs.insert(margs.end(), mt.begin(), mt.end());
    if (o.pairs == "exhaustive") {
      Say(o, "colmap exhaustive_matcher");
      colmap.Run("exhaustive_matcher", margs);
    } else {
      margs.insert(margs.end(), {"--match_list_path", (out / "pairs.txt").string(),
                                 "--match_type", "pairs"});
      Say(o, "colmap matches_importer (SIFT matching of the listed pairs)");
      colmap.Run("matches_importer", margs);
    }
  } else {
    // The pairs' matches from their files, in the plan's order.
    std::vector<PairMatches> raw;
    for (const auto& pair : pairs) {
      const fs::path file = out / kSfmMatchesDir /
                            PairMatchFileName(r.images[pair.first], r.images[pair.second]);
      auto kept = ReadCompleteMatchFile(file.string());
      RCM_CHECK(kept.has_value(), "pair ", r.images[pair.first], " ", r.images[pair.second],
                " has no complete match file ", file.string(), "; pass --resume to match it");
      raw.push_back({pair, std::move(kept->matches)});
    }
    // 4. Tracks: the three modes side by side, the chosen one for COLMAP.
    // Each image's detected keypoints: from its file, or computed here.
    std::vector<std::vector<Point2f>> detected(paths.size());
    std::unique_ptr<ImageSetMatcher> local;
    for (int i = 0; i < static_cast<int>(paths.size()); ++i) {
      const fs::path file = out / kSfmKeypointsDir / SfmKeypointFileName(r.images[i]);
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
      Say(o, line);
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
        ids[i] = db.AddImage(r.images[i], camera_ids.back());
        db.SetKeypoints(ids[i], chosen.keypoints[i]);
        continue;
      }
      const auto exif = ExifFocalLengthPixels(paths[i], sizes[i].width, sizes[i].height);
      if (!o.single_camera || shared_camera < 0) {
        const int64_t cam = db.AddCamera(MakeCamera(o, sizes[i], exif));
        if (o.single_camera) shared_camera = cam;
        ids[i] = db.AddImage(r.images[i], cam);
      } else {
        ids[i] = db.AddImage(r.images[i], shared_camera);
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
    Say(o, "colmap matches_importer (geometric verification of " + std::to_string(pairs.size()) +
               " pairs)");
    colmap.Run("matches_importer", vargs);
  }
  r.verified_matches = ColmapDatabase::Open(db_path).VerifiedMatches();
  if (!plan.known_cameras.empty()) {
    // Known poses: points triangulated with the cameras fixed.
    const fs::path input = out / kSfmKnownPosesDir;
    WriteKnownPoseModel(input, plan, ids, camera_ids);
    Say(o, std::to_string(r.verified_matches) +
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
    Say(o, std::to_string(points) + " points triangulated at the " +
               std::to_string(r.registered) + " known cameras; model in " +
               r.model_dir.string());
    return r;
  }
  Say(o, std::to_string(r.verified_matches) + " verified matches; colmap mapper");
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
    Say(o, "colmap mapper made no model; again with --Mapper.multiple_models 0");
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
  Say(o, std::to_string(r.registered) + " of " + std::to_string(r.images.size()) +
             " images registered; model in " + r.model_dir.string());
  return r;
}

}  // namespace rcm
