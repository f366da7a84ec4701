// Matching a list of image pairs into one match file per pair (`rcm match
// --pairs`, and the files `rcm sfm` keeps): one matcher and its per-image
// cache for the whole list, progress as it goes, each file written whole or
// not at all, a run that can be resumed, and a bad line or an unreadable image
// that fails its own pairs only.
#pragma once

#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "rcm/matching/match_io.h"
#include "rcm/matching/image_set_matcher.h"

namespace rcm {

// The file that holds the matches of (name0, name1) in an output folder:
// SafeFileName(name0) + "__" + SafeFileName(name1) + extension.
std::string PairMatchFileName(const std::string& name0, const std::string& name1,
                              const std::string& extension = ".txt");

// The match file at `path` when it reads back whole (ReadMatches), else
// nullopt: missing, or not a match file.
std::optional<MatchFile> ReadCompleteMatchFile(const std::string& path);

// The matcher settings that results depend on, as JSON (weights, keypoints,
// threshold when set, resize, features, ratio): what a resumed run must share
// with the files already on disk.
nlohmann::ordered_json MatcherSettingsJson(const MatcherOptions& matcher);

// How a folder that holds one run of a tool (its settings in run.json beside
// what the run wrote) is taken over; shared by `rcm match --pairs` and
// `rcm sfm`.
struct RunFolderOptions {
  // The tool, named in the errors ("rcm sfm").
  std::string tool;
  // Continue the run in the folder: its run.json must equal the settings.
  bool resume = false;
  // Clear what the run wrote (the `clear` callback) and start over.
  bool overwrite = false;
  // The settings listed when a resumed run's differ ("method, weights, ...").
  std::string settings_named;
  // The advice of the error on a folder in use ("pass --resume to ...").
  std::string in_use_advice;
};

// Makes `dir` ready for a run with `settings`: a new or empty folder, one
// whose run has the same settings (resume) or one cleared by `clear`
// (overwrite); then writes `settings` to dir/run.json. Throws rcm::Error
// naming the folder when it is a file, holds something else, holds a run
// with other settings or an unreadable run.json, or cannot be written.
void PrepareRunFolder(const std::string& dir, const nlohmann::ordered_json& settings,
                      const RunFolderOptions& options,
                      const std::function<void(const std::filesystem::path&)>& clear);

struct PairMatchingOptions {
  // The matcher (method, weights, ...) and its per-image cache.
  ImageSetMatcherOptions matcher;
  // The folder the pairs file's names are relative to.
  std::string images;
  // The folder of the match files (created when missing): one file per pair
  // (PairMatchFileName), run.json (the settings) and, when pairs fail,
  // failed.txt (one line per failure).
  std::string output_dir;
  // The match files' format: ".txt" or ".json" (rcm/matching/match_io.h).
  std::string extension = ".txt";
  // Continue a run in output_dir (same settings in run.json): pairs whose file
  // is complete are kept, the others matched.
  bool resume = false;
  // Replace what a run wrote in output_dir (its match files, run.json,
  // failed.txt); other files are left alone.
  bool overwrite = false;
  // Progress and warnings (null: silent).
  std::ostream* progress = nullptr;

  // Throws rcm::Error naming the first bad field.
  void Check() const;
};

struct PairMatchingResult {
  int pairs = 0;       // pair lines (well formed, duplicates removed)
  int matched = 0;     // matched and written by this run
  int resumed = 0;     // complete files kept from an earlier run
  int failed = 0;      // malformed lines and pairs that failed, one line each in `errors`
  int duplicates = 0;  // lines repeating an earlier pair (same order), skipped
  std::vector<std::string> errors;  // "pairs file F line N: ..."
  double seconds = 0;               // matching time of this run
  ImageSetMatcherStats stats;       // the matcher's per-image work
};

// Matches every pair line of `pairs_file` (hloc's format, names relative to
// options.images), image name0 as image 0. A malformed line, a pair whose
// file name collides with another's, a missing or unreadable image or a
// matcher error fails that line (an entry in `errors`, naming the line) and
// the others go on. Throws rcm::Error, before matching anything, on bad
// options, a missing pairs file or image folder, an output folder that is the
// image folder, or one that holds another run (neither resume nor overwrite)
// or a run with other settings (resume).
PairMatchingResult MatchPairsFile(const std::string& pairs_file,
                                  const PairMatchingOptions& options);

}  // namespace rcm
