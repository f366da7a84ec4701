#include "rcm/sfm/pair_matching.h"

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

#include "rcm/eval/runner.h"
#include "rcm/sfm/image_pairs.h"
#include "rcm/util/check.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;

// What a run writes in its folder besides the match files.
constexpr char kSettingsFile[] = "run.json";
constexpr char kFailedFile[] = "failed.txt";

// A match file of a run (NAME0__NAME1.txt|.json), or one a run cut short left
// half-written (.tmp).
bool IsMatchFile(const fs::path& p) {
  const std::string name = p.filename().string();
  return name.find("__") != std::string::npos &&
         (p.extension() == ".txt" || p.extension() == ".json" || p.extension() == ".tmp");
}

Json Settings(const PairMatchingOptions& o) {
  Json j;
  j["command"] = "match --pairs";
  j["method"] = MatcherMethodName(o.matcher.matcher.method);
  j["matcher"] = MatcherSettingsJson(o.matcher.matcher);
  j["images"] = fs::weakly_canonical(o.images).string();
  j["format"] = o.extension;
  return j;
}

}  // namespace

void PrepareRunFolder(const std::string& dir, const Json& settings, const RunFolderOptions& options,
                      const std::function<void(const fs::path&)>& clear) {
  const fs::path out(dir);
  std::error_code ec;
  RCM_CHECK(!fs::exists(out, ec) || fs::is_directory(out, ec), "output folder ", dir,
            " exists and is not a folder");
  const bool in_use = fs::exists(out, ec) && !fs::is_empty(out, ec);
  if (in_use && options.overwrite) {
    clear(out);
  } else if (in_use && options.resume) {
    const fs::path run = out / kSettingsFile;
    RCM_CHECK(fs::exists(run, ec), "output folder ", dir, " holds no ", options.tool,
              " run (no run.json); refusing to resume into it");
    Json before;
    try {
      std::ifstream in(run);
      before = Json::parse(in);
    } catch (const std::exception& e) {
      RCM_THROW("cannot read ", run.string(), ": ", e.what());
    }
    RCM_CHECK(before == settings, "cannot resume the run in ", dir,
              ": its settings (run.json) differ from these (", options.settings_named,
              "); use --overwrite to start over");
  } else if (in_use) {
    RCM_THROW("output folder ", dir, " exists and is not empty; ", options.in_use_advice);
  }
  fs::create_directories(out, ec);
  RCM_CHECK(fs::is_directory(out, ec), "cannot create the output folder ", dir);
  std::ofstream(out / kSettingsFile) << settings.dump(2) << "\n";
  RCM_CHECK(fs::exists(out / kSettingsFile, ec), "cannot write ", (out / kSettingsFile).string());
}

std::string PairMatchFileName(const std::string& name0, const std::string& name1,
                              const std::string& extension) {
  return SafeFileName(name0) + "__" + SafeFileName(name1) + extension;
}

std::optional<MatchFile> ReadCompleteMatchFile(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return std::nullopt;
  try {
    return ReadMatches(path);
  } catch (const Error&) {
    return std::nullopt;
  }
}

nlohmann::ordered_json MatcherSettingsJson(const MatcherOptions& m) {
  Json j;
  j["weights"] = m.weights;
  j["max_keypoints"] = m.max_keypoints;
  if (m.match_threshold) j["match_threshold"] = *m.match_threshold;
  j["resize_long_side"] = m.resize_long_side;
  j["max_features"] = m.max_features;
  j["ratio"] = m.ratio;
  // Only when set: run folders of float32 runs keep their settings.
  if (m.precision != Precision::kFloat32) j["precision"] = PrecisionName(m.precision);
  if (m.max_fine_std) j["max_fine_std"] = *m.max_fine_std;
  if (m.zoom_gap) j["zoom_gap"] = *m.zoom_gap;
  if (m.epipolar_band) j["epipolar_band"] = *m.epipolar_band;
  if (m.peak_ratio) j["peak_ratio"] = *m.peak_ratio;
  if (m.rotation_search_below) j["rotation_search_below"] = *m.rotation_search_below;
  return j;
}

void PairMatchingOptions::Check() const {
  matcher.Check();
  matcher.matcher.Check();
  RCM_CHECK(!images.empty(), "no image folder given (--images)");
  RCM_CHECK(!output_dir.empty(), "no output folder given (--output-dir)");
  RCM_CHECK(extension == ".txt" || extension == ".json",
            "match file format must be .txt or .json, got '", extension, "'");
  RCM_CHECK(!(resume && overwrite), "--resume and --overwrite exclude each other");
}

PairMatchingResult MatchPairsFile(const std::string& pairs_file,
                                  const PairMatchingOptions& options) {
  PairMatchingOptions o = options;
  o.Check();
  std::error_code ec;
  RCM_CHECK(fs::is_directory(o.images, ec), "image folder ", o.images, " does not exist");
  RCM_CHECK(!fs::exists(o.output_dir, ec) ||
                fs::weakly_canonical(o.output_dir) != fs::weakly_canonical(o.images),
            "the output folder must not be the image folder");
  const PairsFile file = ReadPairsFile(pairs_file);
  if (TakesWeights(o.matcher.matcher.method) && o.matcher.matcher.weights.empty()) {
    o.matcher.matcher.weights = DefaultWeightsPath(o.matcher.matcher.method);
  }

  PairMatchingResult r;
  r.errors = file.errors;
  // The images in order of first mention, and each pair line's output file.
  ImageNumbering images;
  std::vector<std::string> paths;
  struct Job {
    const PairLine* pair;
    int i, j;
    std::string file;
  };
  std::vector<Job> jobs;
  std::map<std::string, const PairLine*> owner;  // output file -> its first line
  for (const PairLine& p : file.pairs) {
    const std::string name = PairMatchFileName(p.name0, p.name1, o.extension);
    const auto [it, fresh] = owner.emplace(name, &p);
    if (!fresh) {
      if (it->second->name0 == p.name0 && it->second->name1 == p.name1) {
        ++r.duplicates;
      } else {
        r.errors.push_back("pairs file " + pairs_file + " line " + std::to_string(p.line) +
                           ": its match file " + name + " is also line " +
                           std::to_string(it->second->line) + "'s (" + it->second->name0 + " " +
                           it->second->name1 + "); rename one of the images");
      }
      continue;
    }
    int ij[2];
    for (int k = 0; k < 2; ++k) {
      const std::string& n = k == 0 ? p.name0 : p.name1;
      const auto [i, added] = images.Add(n);
      if (added) paths.push_back((fs::path(o.images) / n).string());
      ij[k] = i;
    }
    jobs.push_back({&p, ij[0], ij[1], (fs::path(o.output_dir) / name).string()});
  }
  r.pairs = static_cast<int>(jobs.size());
  RCM_CHECK(r.pairs > 0 || !r.errors.empty(), "pairs file ", pairs_file, " names no pairs");

  RunFolderOptions folder;
  folder.tool = "rcm match --pairs";
  folder.resume = o.resume;
  folder.overwrite = o.overwrite;
  folder.settings_named = "method, weights, matcher options, image folder or format";
  folder.in_use_advice =
      "pass --resume to continue its run, or --overwrite to replace its match files";
  PrepareRunFolder(o.output_dir, Settings(o), folder, [](const fs::path& out) {
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(out)) {
      if (e.is_regular_file() && IsMatchFile(e.path())) fs::remove(e.path(), ec);
    }
    fs::remove(out / kFailedFile, ec);
  });
  Progress progress("match " + MatcherMethodName(o.matcher.matcher.method),
                    static_cast<int>(jobs.size()), o.progress);
  for (const std::string& e : r.errors) progress.Warn(e);
  // Pairs with a complete file from the run being resumed are kept; the
  // matcher (weights) is built only when something is left to match.
  std::vector<const Job*> todo;
  for (const Job& job : jobs) {
    if (o.resume && ReadCompleteMatchFile(job.file)) {
      ++r.resumed;
      progress.Step(false, true);
    } else {
      todo.push_back(&job);
    }
  }
  std::unique_ptr<ImageSetMatcher> matcher;
  if (!todo.empty()) matcher = CreateImageSetMatcher(paths, o.matcher);
  const auto start = std::chrono::steady_clock::now();
  for (const Job* job : todo) {
    try {
      const Matches m = matcher->Match(job->i, job->j);
      MatchFileInfo info;
      info.method = matcher->Name();
      info.image0 = job->pair->name0;
      info.image1 = job->pair->name1;
      const cv::Size s0 = matcher->Size(job->i), s1 = matcher->Size(job->j);
      info.size0 = {s0.width, s0.height};
      info.size1 = {s1.width, s1.height};
      WriteMatches(job->file, m, info);
      ++r.matched;
      progress.Step(false);
    } catch (const std::exception& e) {
      // An unreadable image (or a matcher error) fails this pair only.
      const std::string message = "pairs file " + pairs_file + " line " +
                                  std::to_string(job->pair->line) + ": " + job->pair->name0 + " " +
                                  job->pair->name1 + ": " + e.what();
      r.errors.push_back(message);
      progress.Warn(message);
      progress.Step(true);
    }
  }
  progress.Finish();
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (matcher) r.stats = matcher->stats();
  r.failed = static_cast<int>(r.errors.size());
  const fs::path failed = fs::path(o.output_dir) / kFailedFile;
  fs::remove(failed, ec);
  if (!r.errors.empty()) {
    std::ofstream out(failed);
    for (const std::string& e : r.errors) out << e << "\n";
  }
  return r;
}

}  // namespace rcm
