// Running a matcher over a benchmark: load each pair's images, match, score,
// report progress on stderr, keep each pair's result in a JSONL log as it
// completes (so an interrupted run loses nothing, and --resume skips what is
// done), and draw match pictures for the first few pairs.
#pragma once

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <ostream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "rcm/eval/homography_benchmark.h"
#include "rcm/eval/pose_benchmark.h"
#include "rcm/matching/matcher.h"

namespace rcm {

// "[label] what 12/24, 2 failed, 0.8 s/pair, ETA 10 s" lines on a stream:
// rewritten in place on a terminal, otherwise at most one line every 5 s
// (and the last one).
class Progress {
 public:
  // `out` may be null: no output. `unit` and `units` name what is counted:
  // "3/5 queries, 2.1 s/query" for "query", "queries".
  Progress(std::string label, int total, std::ostream* out, std::string unit = "pair",
           std::string units = "pairs");
  // One more pair (or unit) done (`failed`: it failed; `skipped`: taken from the log).
  void Step(bool failed, bool skipped = false);
  // Writes the final line.
  void Finish();
  // A warning on its own line (e.g. a failed pair), keeping the progress line.
  // After 10, one more line says that further warnings are not shown.
  void Warn(const std::string& message);

 private:
  void Print(bool final);
  std::string label_;
  std::string unit_, units_;
  int total_ = 0, done_ = 0, failed_ = 0, skipped_ = 0;
  std::ostream* out_ = nullptr;
  bool tty_ = false;
  int warnings_ = 0;
  std::chrono::steady_clock::time_point start_, last_print_;
};

// Per-pair results as JSON lines. Each record carries "benchmark", "method",
// "settings" and "pair"; a record is found again only when all four match.
class ResultsLog {
 public:
  // Opens `path` for appending. With `resume`, its records are read first
  // (malformed lines, e.g. a last line cut by an interrupt, are skipped);
  // without, the file is started afresh. Throws rcm::Error naming the path
  // when it cannot be written.
  ResultsLog(const std::filesystem::path& path, bool resume);
  // The stored record for this pair, or null.
  const nlohmann::json* Find(const std::string& benchmark, const std::string& method,
                             const std::string& settings, const std::string& pair) const;
  // Appends and flushes one record (it must hold the four keys above).
  void Append(const nlohmann::json& record);
  const std::filesystem::path& path() const { return path_; }
  int resumed() const { return static_cast<int>(records_.size()); }

 private:
  static std::string Key(const std::string& benchmark, const std::string& method,
                         const std::string& settings, const std::string& pair);
  std::filesystem::path path_;
  std::ofstream out_;
  std::map<std::string, nlohmann::json> records_;
};

// JSON forms of per-pair results (infinite errors are written as null).
nlohmann::json ToJson(const HomographyPairResult& r);
HomographyPairResult HomographyPairResultFromJson(const nlohmann::json& j);
nlohmann::json ToJson(const PosePairResult& r);
PosePairResult PosePairResultFromJson(const nlohmann::json& j);

// Settings shared by both runs.
struct RunOptions {
  // Row name of the method in tables and logs ("sift", "rcm", ...).
  std::string label;
  // What else identifies the run in the log (matcher and estimator settings);
  // a resumed record is used only when it matches.
  std::string settings;
  // Evaluate only the first this many pairs (0: all).
  int max_pairs = 0;
  // Draw match pictures of the first this many pairs into picture_dir.
  int picture_pairs = 0;
  std::filesystem::path picture_dir;
  // Per-pair log (may be null).
  ResultsLog* log = nullptr;
  // Progress stream (null: silent).
  std::ostream* progress = nullptr;
};

// Runs `matcher` on each pair: image 1 and view k are read with
// ReadGrayImage and matched; an image that fails to load or a matcher error
// gives a failed pair (with a warning on `progress`), and the run goes on.
std::vector<HomographyPairResult> RunHomographyEval(Matcher& matcher,
                                                    const std::vector<HomographyPair>& pairs,
                                                    const HomographyOptions& homography,
                                                    const RunOptions& run);

// Runs `matcher` on each pair: images image_root/name0 and image_root/name1
// are read with ReadGrayImage, prepared with PreparePoseView (resize, EXIF
// rotation) and matched; the ground truth is rotated with them.
std::vector<PosePairResult> RunPoseEval(Matcher& matcher, const std::vector<PosePair>& pairs,
                                        const std::filesystem::path& image_root,
                                        int resize_long_side, const PoseEvalOptions& eval,
                                        const RunOptions& run);

// A file name made from a pair name: characters other than letters, digits,
// '-', '_' and '.' become '_'.
std::string SafeFileName(const std::string& name);

}  // namespace rcm
