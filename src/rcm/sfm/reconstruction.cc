#include "rcm/sfm/reconstruction.h"

#include <algorithm>
#include <chrono>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>

#include "rcm/eval/runner.h"
#include "rcm/io/image.h"
#include "rcm/matching/match_io.h"
#include "rcm/io/photo_folder.h"
#include "rcm/matching/image_set_matcher.h"
#include "rcm/sfm/colmap_model.h"
#include "rcm/sfm/colmap_runner.h"
#include "rcm/sfm/colmap_stages.h"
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

void WriteLines(const fs::path& path, const std::vector<std::string>& lines) {
  std::ofstream out(path);
  for (const auto& l : lines) out << l << "\n";
  RCM_CHECK(out.good(), "cannot write ", path.string());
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
      SfmProgress(o, "skipping unreadable image " + name + " (" + e.what() + ")");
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
  const ColmapRunner colmap = Colmap(o);
  const std::string db_path = (out / "database.db").string();
  fs::remove(db_path, ec);
  // 4-5. The database: COLMAP's own SIFT, or rcm's matches as tracks.
  SfmDatabaseIds ids;
  if (IsColmapSift(o)) {
    MatchWithColmapSift(plan, colmap, db_path);
  } else {
    ids = ImportSfmMatches(plan, colmap, db_path, &r);
  }
  r.verified_matches = ColmapDatabase::Open(db_path).VerifiedMatches();
  // 6. The model.
  if (!plan.known_cameras.empty()) {
    TriangulateAtKnownCameras(plan, colmap, db_path, ids, &r);
  } else {
    MapWithColmap(plan, colmap, db_path, &r);
  }
  return r;
}

}  // namespace rcm
