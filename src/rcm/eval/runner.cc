#include "rcm/eval/runner.h"

#include <cmath>
#include <cstdio>
#include <exception>
#include <iostream>
#include <limits>

#include <unistd.h>

#include "rcm/matching/draw_matches.h"
#include "rcm/io/image.h"
#include "rcm/matching/matcher.h"
#include "rcm/util/check.h"

namespace rcm {
namespace {

// The images as `matcher` wants them: colour for ALIKE (a network on RGB),
// grey for the others (ReadImageForMethod); matchers the tools do not
// name (tests' stand-ins) get grey.
cv::Mat ReadImageFor(const Matcher& matcher, const std::string& path) {
  const std::string name = matcher.Name();
  if (name == "alike-n" || name == "alike-l") {
    return ReadImageForMethod(path, ParseMatcherMethod(name));
  }
  return ReadGrayImage(path);
}

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr double kInf = std::numeric_limits<double>::infinity();

nlohmann::json Number(double v) { return std::isfinite(v) ? nlohmann::json(v) : nullptr; }
double NumberOrInf(const nlohmann::json& j, const char* key) {
  const auto it = j.find(key);
  return it == j.end() || it->is_null() ? kInf : it->get<double>();
}

std::string FormatSeconds(double s) {
  char buf[32];
  if (s < 60) {
    std::snprintf(buf, sizeof(buf), "%.0f s", s);
  } else if (s < 3600) {
    std::snprintf(buf, sizeof(buf), "%d min %02d s", static_cast<int>(s) / 60,
                  static_cast<int>(s) % 60);
  } else {
    std::snprintf(buf, sizeof(buf), "%d h %02d min", static_cast<int>(s) / 3600,
                  (static_cast<int>(s) % 3600) / 60);
  }
  return buf;
}

// Match pictures colour each match by correctness: confidence 1 (green)
// when `correct[i]`, else 0 (red); `what` says what correct means.
void WritePicture(const RunOptions& run, Progress& progress, const std::string& pair,
                  const cv::Mat& image0, const cv::Mat& image1, Matches matches,
                  const std::vector<char>& correct, const std::string& what) {
  try {
    int n_correct = 0;
    for (std::size_t i = 0; i < matches.size(); ++i) n_correct += correct[i] != 0;
    matches.confidence.assign(matches.size(), 0.f);
    for (std::size_t i = 0; i < matches.size(); ++i) matches.confidence[i] = correct[i] ? 1.f : 0.f;
    DrawMatchesOptions draw;
    draw.title = run.label + "  " + pair + "  " + std::to_string(n_correct) + " correct (green: " +
                 what + ")";
    const cv::Mat picture = DrawMatches(image0, image1, matches, draw);
    fs::create_directories(run.picture_dir);
    WriteImage((run.picture_dir / (SafeFileName(pair) + ".png")).string(), picture);
  } catch (const std::exception& e) {
    progress.Warn("pair " + pair + ": cannot draw the match picture: " + e.what());
  }
}

template <typename Result>
nlohmann::json Record(const char* benchmark, const RunOptions& run, const Result& r) {
  nlohmann::json j = ToJson(r);
  j["benchmark"] = benchmark;
  j["method"] = run.label;
  j["settings"] = run.settings;
  return j;
}

}  // namespace

// --- Progress ----------------------------------------------------------------

Progress::Progress(std::string label, int total, std::ostream* out, std::string unit,
                   std::string units)
    : label_(std::move(label)),
      unit_(std::move(unit)),
      units_(std::move(units)),
      total_(total),
      out_(out) {
  tty_ = out_ == &std::cerr && ::isatty(STDERR_FILENO);
  start_ = last_print_ = Clock::now();
}

void Progress::Step(bool failed, bool skipped) {
  ++done_;
  failed_ += failed;
  skipped_ += skipped;
  const auto now = Clock::now();
  const double since = std::chrono::duration<double>(now - last_print_).count();
  if (done_ < total_ && (since >= (tty_ ? 0.2 : 5.0) || done_ == 1)) Print(false);
}

void Progress::Finish() { Print(true); }

void Progress::Warn(const std::string& message) {
  constexpr int kMaxWarnings = 10;
  if (out_ == nullptr || warnings_ > kMaxWarnings) return;
  *out_ << (tty_ ? "\r\033[K" : "") << "[" << label_ << "] "
        << (warnings_ < kMaxWarnings ? message
                                     : "more warnings not shown (the results log has them)")
        << std::endl;
  ++warnings_;
}

void Progress::Print(bool final) {
  if (out_ == nullptr) return;
  last_print_ = Clock::now();
  const double elapsed = std::chrono::duration<double>(last_print_ - start_).count();
  const int run = done_ - skipped_;
  const double per_pair = run > 0 ? elapsed / run : 0.0;
  char buf[256];
  std::snprintf(buf, sizeof(buf), "[%s] %d/%d %s", label_.c_str(), done_, total_, units_.c_str());
  std::string line = buf;
  if (failed_ > 0) line += ", " + std::to_string(failed_) + " failed";
  if (skipped_ > 0) line += ", " + std::to_string(skipped_) + " from the log";
  if (run > 0) {
    std::snprintf(buf, sizeof(buf), ", %.2f s/%s", per_pair, unit_.c_str());
    line += buf;
  }
  if (final) {
    line += ", done in " + FormatSeconds(elapsed);
  } else if (run > 0 && done_ < total_) {
    line += ", ETA " + FormatSeconds(per_pair * (total_ - done_));
  }
  if (tty_) {
    *out_ << "\r\033[K" << line << (final ? "\n" : "") << std::flush;
  } else {
    *out_ << line << std::endl;
  }
}

// --- ResultsLog ------------------------------------------------------------

ResultsLog::ResultsLog(const fs::path& path, bool resume) : path_(path) {
  if (resume) {
    std::ifstream in(path);
    std::string line;
    while (in && std::getline(in, line)) {
      if (line.empty()) continue;
      const nlohmann::json j = nlohmann::json::parse(line, nullptr, /*allow_exceptions=*/false);
      if (!j.is_object() || !j.contains("benchmark") || !j.contains("method") ||
          !j.contains("settings") || !j.contains("pair")) {
        continue;  // e.g. a line cut short by an interrupt
      }
      try {
        records_[Key(j["benchmark"].get<std::string>(), j["method"].get<std::string>(),
                     j["settings"].get<std::string>(), j["pair"].get<std::string>())] = j;
      } catch (const nlohmann::json::exception&) {
        continue;
      }
    }
  }
  const fs::path dir = path.parent_path();
  std::error_code ec;
  if (!dir.empty() && !fs::is_directory(dir, ec)) {
    RCM_THROW("cannot write results log ", path.string(), ": folder ", dir.string(),
              " does not exist");
  }
  out_.open(path, resume ? std::ios::app : std::ios::trunc);
  if (!out_) RCM_THROW("cannot write results log ", path.string());
}

std::string ResultsLog::Key(const std::string& benchmark, const std::string& method,
                            const std::string& settings, const std::string& pair) {
  return benchmark + '\n' + method + '\n' + settings + '\n' + pair;
}

const nlohmann::json* ResultsLog::Find(const std::string& benchmark, const std::string& method,
                                       const std::string& settings,
                                       const std::string& pair) const {
  const auto it = records_.find(Key(benchmark, method, settings, pair));
  return it == records_.end() ? nullptr : &it->second;
}

void ResultsLog::Append(const nlohmann::json& record) {
  out_ << record.dump() << '\n';
  out_.flush();
  if (!out_) RCM_THROW("cannot write results log ", path_.string());
}

// --- JSON forms --------------------------------------------------------------

nlohmann::json ToJson(const HomographyPairResult& r) {
  nlohmann::json j;
  j["pair"] = r.name;
  j["sequence"] = r.sequence;
  j["failed"] = r.failed;
  if (r.failed) j["error"] = r.error;
  j["matches"] = r.num_matches;
  j["homography_found"] = r.homography_found;
  j["inliers"] = r.num_inliers;
  j["corner_error"] = Number(r.corner_error);
  j["mma"] = std::vector<double>(r.mma.begin(), r.mma.end());
  j["seconds"] = r.seconds;
  if (r.quarter_turns != 0) j["quarter_turns"] = r.quarter_turns;  // only when turned
  return j;
}

HomographyPairResult HomographyPairResultFromJson(const nlohmann::json& j) {
  HomographyPairResult r;
  try {
    r.name = j.at("pair").get<std::string>();
    r.sequence = j.at("sequence").get<std::string>();
    r.failed = j.at("failed").get<bool>();
    r.error = j.value("error", "");
    r.num_matches = j.at("matches").get<int>();
    r.homography_found = j.at("homography_found").get<bool>();
    r.num_inliers = j.at("inliers").get<int>();
    r.corner_error = NumberOrInf(j, "corner_error");
    const auto mma = j.at("mma").get<std::vector<double>>();
    RCM_CHECK(mma.size() == r.mma.size(), "'mma' has ", mma.size(), " values, expected ",
              r.mma.size());
    std::copy(mma.begin(), mma.end(), r.mma.begin());
    r.seconds = j.at("seconds").get<double>();
    r.quarter_turns = j.value("quarter_turns", 0);
  } catch (const nlohmann::json::exception& e) {
    RCM_THROW("malformed homography result record: ", e.what());
  }
  return r;
}

nlohmann::json ToJson(const PosePairResult& r) {
  nlohmann::json j;
  j["pair"] = r.name;
  j["failed"] = r.failed;
  if (r.failed) j["error"] = r.error;
  j["matches"] = r.num_matches;
  j["pose_found"] = r.pose_found;
  j["inliers"] = r.num_inliers;
  j["rotation_error"] = Number(r.rotation_error);
  j["translation_error"] = Number(r.translation_error);
  j["precision"] = r.precision;
  j["seconds"] = r.seconds;
  if (r.quarter_turns != 0) j["quarter_turns"] = r.quarter_turns;  // only when turned
  return j;
}

PosePairResult PosePairResultFromJson(const nlohmann::json& j) {
  PosePairResult r;
  try {
    r.name = j.at("pair").get<std::string>();
    r.failed = j.at("failed").get<bool>();
    r.error = j.value("error", "");
    r.num_matches = j.at("matches").get<int>();
    r.pose_found = j.at("pose_found").get<bool>();
    r.num_inliers = j.at("inliers").get<int>();
    r.rotation_error = NumberOrInf(j, "rotation_error");
    r.translation_error = NumberOrInf(j, "translation_error");
    r.precision = j.at("precision").get<double>();
    r.seconds = j.at("seconds").get<double>();
    r.quarter_turns = j.value("quarter_turns", 0);
  } catch (const nlohmann::json::exception& e) {
    RCM_THROW("malformed pose result record: ", e.what());
  }
  return r;
}

std::string SafeFileName(const std::string& name) {
  std::string out = name;
  for (char& c : out) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '-' || c == '_' || c == '.';
    if (!ok) c = '_';
  }
  return out;
}

// --- Runs ----------------------------------------------------------------------

std::vector<HomographyPairResult> RunHomographyEval(Matcher& matcher,
                                                    const std::vector<HomographyPair>& pairs,
                                                    const HomographyOptions& homography,
                                                    const RunOptions& run) {
  homography.Check();
  const int n = run.max_pairs > 0 ? std::min<int>(run.max_pairs, static_cast<int>(pairs.size()))
                                  : static_cast<int>(pairs.size());
  std::vector<HomographyPairResult> results;
  Progress progress(run.label + " homography", n, run.progress);
  fs::path cached_path;
  cv::Mat cached_image;
  for (int i = 0; i < n; ++i) {
    const HomographyPair& pair = pairs[i];
    const std::string name = pair.Name();
    if (run.log != nullptr) {
      if (const nlohmann::json* j = run.log->Find("homography", run.label, run.settings, name)) {
        results.push_back(HomographyPairResultFromJson(*j));
        progress.Step(results.back().failed, /*skipped=*/true);
        continue;
      }
    }
    HomographyPairResult r;
    try {
      if (pair.image0 != cached_path) {
        cached_image = ReadImageFor(matcher, pair.image0.string());
        cached_path = pair.image0;
      }
      const cv::Mat image0 = cached_image;
      const cv::Mat image1 = ReadImageFor(matcher, pair.image1.string());
      const auto start = Clock::now();
      const Matches matches = matcher.Match(image0, image1);
      const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
      r = EvaluateHomographyPair(pair, matches, image0.size(), homography);
      r.seconds = seconds;
      if (i < run.picture_pairs && !run.picture_dir.empty()) {
        std::vector<char> correct(matches.size(), 0);
        for (std::size_t m = 0; m < matches.size(); ++m) {
          const cv::Point2d w = WarpPoint(pair.H, {matches.points0[m].x, matches.points0[m].y});
          correct[m] = std::hypot(w.x - matches.points1[m].x, w.y - matches.points1[m].y) <= 3.0;
        }
        cv::Mat color0, color1;
        try {
          color0 = ReadColorImage(pair.image0.string());
          color1 = ReadColorImage(pair.image1.string());
        } catch (const std::exception&) {
          color0 = image0;
          color1 = image1;
        }
        WritePicture(run, progress, name, color0, color1, matches, correct, "within 3 px of H_gt");
      }
    } catch (const std::exception& e) {
      r = FailedHomographyPair(pair, e.what());
      progress.Warn("pair " + name + " failed: " + e.what());
    }
    if (run.log != nullptr) run.log->Append(Record("homography", run, r));
    results.push_back(r);
    progress.Step(r.failed);
  }
  progress.Finish();
  return results;
}

std::vector<PosePairResult> RunPoseEval(Matcher& matcher, const std::vector<PosePair>& pairs,
                                        const fs::path& image_root, int resize_long_side,
                                        const PoseEvalOptions& eval, const RunOptions& run) {
  eval.Check();
  RCM_CHECK(resize_long_side >= 0, "resize must be >= 0, got ", resize_long_side);
  const int n = run.max_pairs > 0 ? std::min<int>(run.max_pairs, static_cast<int>(pairs.size()))
                                  : static_cast<int>(pairs.size());
  std::vector<PosePairResult> results;
  Progress progress(run.label + " pose", n, run.progress);
  for (int i = 0; i < n; ++i) {
    const PosePair& pair = pairs[i];
    const std::string name = pair.Name();
    if (run.log != nullptr) {
      if (const nlohmann::json* j = run.log->Find("pose", run.label, run.settings, name)) {
        results.push_back(PosePairResultFromJson(*j));
        progress.Step(results.back().failed, /*skipped=*/true);
        continue;
      }
    }
    PosePairResult r;
    try {
      const PoseView view0 = PreparePoseView(ReadImageFor(matcher, (image_root / pair.name0).string()),
                                             pair.K0, pair.rot0, resize_long_side);
      const PoseView view1 = PreparePoseView(ReadImageFor(matcher, (image_root / pair.name1).string()),
                                             pair.K1, pair.rot1, resize_long_side);
      const cv::Matx44d T = RotateRelativePose(pair.T_0to1, pair.rot0, pair.rot1);
      const auto start = Clock::now();
      const Matches matches = matcher.Match(view0.image, view1.image);
      const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
      r = EvaluatePosePair(name, matches, view0.K, view1.K, T, eval);
      r.seconds = seconds;
      if (i < run.picture_pairs && !run.picture_dir.empty()) {
        std::vector<cv::Point2d> p0, p1;
        for (std::size_t m = 0; m < matches.size(); ++m) {
          p0.emplace_back(matches.points0[m].x, matches.points0[m].y);
          p1.emplace_back(matches.points1[m].x, matches.points1[m].y);
        }
        const std::vector<double> errors = SymmetricEpipolarErrors(
            NormalizePoints(p0, view0.K), NormalizePoints(p1, view1.K),
            EssentialFromPose(T.get_minor<3, 3>(0, 0), cv::Vec3d(T(0, 3), T(1, 3), T(2, 3))));
        std::vector<char> correct(errors.size());
        for (std::size_t m = 0; m < errors.size(); ++m) {
          correct[m] = errors[m] < eval.epipolar_threshold;
        }
        char what[64];
        std::snprintf(what, sizeof(what), "epipolar error < %g", eval.epipolar_threshold);
        WritePicture(run, progress, name, view0.image, view1.image, matches, correct, what);
      }
    } catch (const std::exception& e) {
      r = FailedPosePair(name, e.what());
      progress.Warn("pair " + name + " failed: " + e.what());
    }
    if (run.log != nullptr) run.log->Append(Record("pose", run, r));
    results.push_back(r);
    progress.Step(r.failed);
  }
  progress.Finish();
  return results;
}

}  // namespace rcm
