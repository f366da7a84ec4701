#include "rcm/eval/homography_benchmark.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>

#include "rcm/matching/match_points.h"
#include "rcm/util/check.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

constexpr const char* kImageExtensions[] = {".png", ".jpg", ".jpeg", ".ppm", ".pgm",
                                            ".pnm", ".bmp", ".tif", ".tiff", ".webp"};

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

// The image `<stem>.<ext>` in dir for a known image extension, or "".
fs::path FindImage(const fs::path& dir, const std::string& stem) {
  std::map<std::string, fs::path> by_ext;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    const fs::path& p = entry.path();
    if (p.stem().string() != stem) continue;
    by_ext.emplace(Lower(p.extension().string()), p);
  }
  for (const char* ext : kImageExtensions) {
    const auto it = by_ext.find(ext);
    if (it != by_ext.end()) return it->second;
  }
  return {};
}

// k for a file named "H_1_k" (k a whole number >= 2), else 0.
int HomographyIndex(const std::string& name) {
  if (name.rfind("H_1_", 0) != 0 || name.size() <= 4) return 0;
  const std::string digits = name.substr(4);
  if (digits.size() > 6 || !std::all_of(digits.begin(), digits.end(),
                                        [](unsigned char c) { return std::isdigit(c); })) {
    return 0;
  }
  const int k = std::stoi(digits);
  return k >= 2 ? k : 0;
}

bool IsSequence(const fs::path& dir) {
  if (!FindImage(dir, "1").empty()) return true;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    if (entry.path().filename().string().rfind("H_1_", 0) == 0) return true;
  }
  return false;
}

}  // namespace

std::string HomographyPair::Name() const { return sequence + "/1-" + std::to_string(k); }

std::vector<fs::path> FindHomographySequences(const std::vector<fs::path>& dirs) {
  std::vector<fs::path> out;
  for (const fs::path& dir : dirs) {
    std::error_code ec;
    if (!fs::exists(dir, ec)) RCM_THROW("homography folder ", dir.string(), " does not exist");
    if (!fs::is_directory(dir, ec)) {
      RCM_THROW("homography path ", dir.string(), " is not a folder");
    }
    if (IsSequence(dir)) {
      out.push_back(dir);
      continue;
    }
    std::vector<fs::path> children;
    for (const auto& entry : fs::directory_iterator(dir, ec)) {
      const std::string name = entry.path().filename().string();
      if (entry.is_directory() && !name.empty() && name[0] != '.') {
        children.push_back(entry.path());
      }
    }
    if (children.empty()) {
      RCM_THROW("homography folder ", dir.string(),
                " holds no sequence: no reference image 1.*, no H_1_k file and no subfolders");
    }
    std::sort(children.begin(), children.end());
    out.insert(out.end(), children.begin(), children.end());
  }
  return out;
}

cv::Matx33d ReadHomographyFile(const fs::path& path) {
  std::ifstream in(path);
  if (!in) RCM_THROW("cannot open homography file ", path.string());
  std::vector<double> values;
  std::string token;
  while (in >> token) {
    std::size_t used = 0;
    double v = 0;
    try {
      v = std::stod(token, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != token.size()) {
      RCM_THROW("homography file ", path.string(), ": '", token, "' is not a number");
    }
    values.push_back(v);
  }
  if (values.size() != 9) {
    RCM_THROW("homography file ", path.string(), " holds ", values.size(),
              " numbers; expected a 3x3 matrix (9 numbers)");
  }
  cv::Matx33d H;
  for (int i = 0; i < 9; ++i) {
    if (!std::isfinite(values[i])) {
      RCM_THROW("homography file ", path.string(), ": entry ", i, " is not finite");
    }
    H.val[i] = values[i];
  }
  if (H(2, 2) == 0.0 || std::abs(cv::determinant(H)) < 1e-12) {
    RCM_THROW("homography file ", path.string(), " holds a singular matrix");
  }
  return H * (1.0 / H(2, 2));
}

std::vector<HomographyPair> LoadHomographySequence(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    RCM_THROW("homography sequence ", dir.string(), " is not a folder");
  }
  const fs::path reference = FindImage(dir, "1");
  if (reference.empty()) {
    RCM_THROW("homography sequence ", dir.string(),
              " has no reference image 1.* (1.png, 1.ppm, 1.jpg, ...)");
  }
  std::vector<std::pair<int, fs::path>> files;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    const int k = HomographyIndex(entry.path().filename().string());
    if (k > 0 && entry.is_regular_file()) files.emplace_back(k, entry.path());
  }
  if (files.empty()) {
    RCM_THROW("homography sequence ", dir.string(),
              " has no ground-truth file H_1_k (k = 2, 3, ...)");
  }
  std::sort(files.begin(), files.end());

  std::string sequence = dir.filename().string();
  if (sequence.empty() || sequence == ".") sequence = fs::absolute(dir).parent_path().filename();
  std::vector<HomographyPair> pairs;
  for (const auto& [k, file] : files) {
    HomographyPair pair;
    pair.sequence = sequence;
    pair.k = k;
    pair.image0 = reference;
    pair.image1 = FindImage(dir, std::to_string(k));
    if (pair.image1.empty()) {  // kept: fails to load, counts as failed
      pair.image1 = dir / (std::to_string(k) + reference.extension().string());
    }
    pair.H = ReadHomographyFile(file);
    pairs.push_back(pair);
  }
  return pairs;
}

HomographySubset SequenceSubset(const std::string& sequence) {
  if (sequence.rfind("i_", 0) == 0) return HomographySubset::kIllumination;
  if (sequence.rfind("v_", 0) == 0) return HomographySubset::kViewpoint;
  return HomographySubset::kAll;
}

std::string HomographySubsetName(HomographySubset subset) {
  switch (subset) {
    case HomographySubset::kAll:
      return "all";
    case HomographySubset::kIllumination:
      return "illumination";
    case HomographySubset::kViewpoint:
      return "viewpoint";
  }
  return "all";
}

HomographyPairResult EvaluateHomographyPair(const HomographyPair& pair, const Matches& matches,
                                            const cv::Size& size0,
                                            const HomographyOptions& options) {
  RCM_CHECK(matches.points0.size() == matches.points1.size(), "pair ", pair.Name(), ": ",
            matches.points0.size(), " points in image 0 but ", matches.points1.size(),
            " in image 1");
  HomographyPairResult r;
  r.name = pair.Name();
  r.sequence = pair.sequence;
  r.num_matches = static_cast<int>(matches.size());
  r.quarter_turns = matches.quarter_turns;

  // A non-finite match counts as a match, never as correct.
  const MatchPoints finite = FiniteMatchPoints(matches);
  const std::vector<cv::Point2d>& p0 = finite.points0;
  const std::vector<cv::Point2d>& p1 = finite.points1;

  // MMA: share of all matches within t px of the ground-truth warp.
  if (r.num_matches > 0) {
    const std::vector<double> errors = ReprojectionErrors(p0, p1, pair.H);
    for (int t = 1; t <= kMmaMaxThreshold; ++t) {
      const auto n = std::count_if(errors.begin(), errors.end(), [t](double e) { return e <= t; });
      r.mma[t - 1] = static_cast<double>(n) / r.num_matches;
    }
  }

  const HomographyResult h = EstimateHomography(p0, p1, options);
  r.homography_found = h.success;
  r.num_inliers = h.num_inliers;
  r.corner_error = h.success ? CornerError(pair.H, h.H, size0.width, size0.height)
                             : std::numeric_limits<double>::infinity();
  return r;
}

HomographyPairResult FailedHomographyPair(const HomographyPair& pair, const std::string& error) {
  HomographyPairResult r;
  r.name = pair.Name();
  r.sequence = pair.sequence;
  r.failed = true;
  r.error = error;
  r.corner_error = std::numeric_limits<double>::infinity();
  return r;
}

HomographySummary SummarizeHomography(const std::vector<HomographyPairResult>& results,
                                      HomographySubset subset) {
  HomographySummary s;
  int ok = 0;
  for (const HomographyPairResult& r : results) {
    if (subset != HomographySubset::kAll && SequenceSubset(r.sequence) != subset) continue;
    ++s.pairs;
    for (std::size_t i = 0; i < s.accuracy.size(); ++i) {
      s.accuracy[i] += r.corner_error < kHomographyAccuracyThresholds[i];
    }
    for (int t = 0; t < kMmaMaxThreshold; ++t) s.mma[t] += r.mma[t];
    if (r.failed) {
      ++s.failed;
    } else {
      ++ok;
      s.matches += r.num_matches;
      s.seconds_per_pair += r.seconds;
    }
  }
  if (s.pairs > 0) {
    for (double& a : s.accuracy) a /= s.pairs;
    for (double& m : s.mma) m /= s.pairs;
  }
  if (ok > 0) {
    s.matches /= ok;
    s.seconds_per_pair /= ok;
  }
  return s;
}

}  // namespace rcm
