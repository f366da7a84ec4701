#include "rcm/eval/pose_benchmark.h"

#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>

#include <opencv2/imgproc.hpp>

#include "rcm/matching/match_points.h"
#include "rcm/matching/rotation_search.h"
#include "rcm/util/check.h"
#include "rcm/util/text_file.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

constexpr int kPairFields = 38;  // 2 names, 2 rotations, 9 + 9 + 16 numbers
constexpr double kInf = std::numeric_limits<double>::infinity();

// The camera frame's rotation that goes with rotating the image by 90 degrees
// counter-clockwise: x' = y, y' = w - 1 - x, so X' = Y, Y' = -X.
const cv::Matx33d kQuarterTurn(0, 1, 0, -1, 0, 0, 0, 0, 1);

cv::Matx33d InPlaneRotation(int rot) {
  cv::Matx33d R = cv::Matx33d::eye();
  for (int i = 0; i < rot; ++i) R = kQuarterTurn * R;
  return R;
}

}  // namespace

std::string PosePair::Name() const { return name0 + " " + name1; }

std::vector<PosePair> ReadPosePairs(const fs::path& path) {
  std::ifstream in(path);
  if (!in) RCM_THROW("cannot open pairs file ", path.string());
  std::vector<PosePair> pairs;
  std::string line;
  int line_number = 0;
  const std::string where_file = path.string();
  while (std::getline(in, line)) {
    ++line_number;
    std::istringstream is(line);
    std::vector<std::string> fields;
    for (std::string f; is >> f;) fields.push_back(f);
    if (fields.empty() || fields[0][0] == '#') continue;
    const std::string where = where_file + " line " + std::to_string(line_number);
    if (static_cast<int>(fields.size()) != kPairFields) {
      RCM_THROW("pairs file ", where, ": ", fields.size(), " fields, expected ", kPairFields,
                " (name0 name1 rot0 rot1 K0(9) K1(9) T_0to1(16))");
    }
    std::vector<double> v(kPairFields, 0.0);
    for (int i = 2; i < kPairFields; ++i) {
      std::size_t used = 0;
      try {
        v[i] = std::stod(fields[i], &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used != fields[i].size() || !std::isfinite(v[i])) {
        RCM_THROW("pairs file ", where, ": field ", i + 1, " '", fields[i],
                  "' is not a finite number");
      }
    }
    PosePair p;
    p.name0 = fields[0];
    p.name1 = fields[1];
    p.line = line_number;
    for (int r = 0; r < 2; ++r) {
      const double rot = v[2 + r];
      if (rot != std::floor(rot) || rot < 0 || rot > 3) {
        RCM_THROW("pairs file ", where, ": rot", r, " is ", fields[2 + r],
                  "; expected 0, 1, 2 or 3 (quarter turns)");
      }
      (r == 0 ? p.rot0 : p.rot1) = static_cast<int>(rot);
    }
    for (int i = 0; i < 9; ++i) {
      p.K0.val[i] = v[4 + i];
      p.K1.val[i] = v[13 + i];
    }
    for (int i = 0; i < 16; ++i) p.T_0to1.val[i] = v[22 + i];
    for (int c = 0; c < 2; ++c) {
      const cv::Matx33d& K = c == 0 ? p.K0 : p.K1;
      if (!(K(0, 0) > 0 && K(1, 1) > 0 && K(2, 0) == 0 && K(2, 1) == 0 && K(2, 2) == 1)) {
        RCM_THROW("pairs file ", where, ": K", c,
                  " is not a camera matrix (needs fx, fy > 0 and last row 0 0 1)");
      }
    }
    const cv::Matx44d& T = p.T_0to1;
    if (T(3, 0) != 0 || T(3, 1) != 0 || T(3, 2) != 0 || T(3, 3) != 1) {
      RCM_THROW("pairs file ", where, ": T_0to1's last row is not 0 0 0 1");
    }
    pairs.push_back(p);
  }
  if (in.bad()) RCM_THROW("error reading pairs file ", path.string());
  if (pairs.empty()) RCM_THROW("pairs file ", path.string(), " has no pairs");
  return pairs;
}

void WritePosePairs(const fs::path& path, const std::vector<PosePair>& pairs) {
  std::ostringstream out;
  out.precision(17);
  for (const PosePair& p : pairs) {
    for (const std::string* name : {&p.name0, &p.name1}) {
      RCM_CHECK(!name->empty() && name->find_first_of(" \t\r\n") == std::string::npos,
                "cannot write pair '", p.name0, "' '", p.name1, "' to ", path.string(),
                ": an image name is empty or holds whitespace");
    }
    out << p.name0 << ' ' << p.name1 << ' ' << p.rot0 << ' ' << p.rot1;
    for (const cv::Matx33d* K : {&p.K0, &p.K1}) {
      for (int i = 0; i < 9; ++i) out << ' ' << K->val[i];
    }
    for (int i = 0; i < 16; ++i) out << ' ' << p.T_0to1.val[i];
    out << '\n';
  }
  WriteTextFileAtomically(path, out.str());
}

PoseView PreparePoseView(const cv::Mat& image, const cv::Matx33d& K, int rotation,
                         int resize_long_side) {
  RCM_CHECK(!image.empty(), "PreparePoseView: the image is empty");
  RCM_CHECK(rotation >= 0 && rotation <= 3, "PreparePoseView: rotation must be 0..3, got ",
            rotation);
  RCM_CHECK(resize_long_side >= 0, "PreparePoseView: resize must be >= 0, got ",
            resize_long_side);
  PoseView view{image, K};
  if (resize_long_side > 0 && std::max(image.cols, image.rows) != resize_long_side) {
    const double s = static_cast<double>(resize_long_side) / std::max(image.cols, image.rows);
    const int w = std::max(1, static_cast<int>(std::lround(image.cols * s)));
    const int h = std::max(1, static_cast<int>(std::lround(image.rows * s)));
    cv::resize(image, view.image, cv::Size(w, h), 0, 0, cv::INTER_LINEAR);
    const cv::Matx33d S(static_cast<double>(w) / image.cols, 0, 0, 0,
                        static_cast<double>(h) / image.rows, 0, 0, 0, 1);
    view.K = S * K;
  }
  for (int i = 0; i < rotation; ++i) {
    // Pixels: x' = y, y' = w - 1 - x, w the width before this quarter turn
    // (the sides swap at each); camera: X' = kQuarterTurn X.
    const double w = i % 2 == 0 ? view.image.cols : view.image.rows;
    const cv::Matx33d A(0, 1, 0, -1, 0, w - 1, 0, 0, 1);
    view.K = A * view.K * kQuarterTurn.t();
  }
  view.image = TurnQuarterTurns(view.image, rotation);
  return view;
}

cv::Matx44d RotateRelativePose(const cv::Matx44d& T_0to1, int rot0, int rot1) {
  RCM_CHECK(rot0 >= 0 && rot0 <= 3 && rot1 >= 0 && rot1 <= 3,
            "RotateRelativePose: rotations must be 0..3, got ", rot0, " and ", rot1);
  auto lift = [](const cv::Matx33d& R) {
    cv::Matx44d T = cv::Matx44d::eye();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) T(r, c) = R(r, c);
    return T;
  };
  return lift(InPlaneRotation(rot1)) * T_0to1 * lift(InPlaneRotation(rot0).t());
}

void PoseEvalOptions::Check() const {
  pose.Check();
  RCM_CHECK(epipolar_threshold > 0 && std::isfinite(epipolar_threshold),
            "PoseEvalOptions.epipolar_threshold must be > 0, got ", epipolar_threshold);
}

PosePairResult EvaluatePosePair(const std::string& name, const Matches& matches,
                                const cv::Matx33d& K0, const cv::Matx33d& K1,
                                const cv::Matx44d& T_0to1, const PoseEvalOptions& options) {
  options.Check();
  RCM_CHECK(matches.points0.size() == matches.points1.size(), "pair ", name, ": ",
            matches.points0.size(), " points in image 0 but ", matches.points1.size(),
            " in image 1");
  PosePairResult r;
  r.name = name;
  r.num_matches = static_cast<int>(matches.size());
  r.quarter_turns = matches.quarter_turns;

  const MatchPoints finite = FiniteMatchPoints(matches);
  const std::vector<cv::Point2d>& p0 = finite.points0;
  const std::vector<cv::Point2d>& p1 = finite.points1;

  const cv::Matx33d R_gt = T_0to1.get_minor<3, 3>(0, 0);
  const cv::Vec3d t_gt(T_0to1(0, 3), T_0to1(1, 3), T_0to1(2, 3));
  if (r.num_matches > 0) {
    const std::vector<double> errors = SymmetricEpipolarErrors(
        NormalizePoints(p0, K0), NormalizePoints(p1, K1), EssentialFromPose(R_gt, t_gt));
    int correct = 0;
    for (double e : errors) correct += e < options.epipolar_threshold;
    r.precision = static_cast<double>(correct) / r.num_matches;
  }

  const RelativePoseResult pose = EstimateRelativePose(p0, p1, K0, K1, options.pose);
  r.pose_found = pose.success;
  r.num_inliers = pose.num_inliers;
  if (pose.success) {
    const PoseError e = ComputePoseError(R_gt, t_gt, pose.R, pose.t);
    r.rotation_error = e.rotation_deg;
    r.translation_error = e.translation_deg;
  } else {
    r.rotation_error = r.translation_error = kInf;
  }
  return r;
}

PosePairResult FailedPosePair(const std::string& name, const std::string& error) {
  PosePairResult r;
  r.name = name;
  r.failed = true;
  r.error = error;
  r.rotation_error = r.translation_error = kInf;
  return r;
}

PoseSummary SummarizePose(const std::vector<PosePairResult>& results) {
  PoseSummary s;
  std::vector<double> errors;
  int ok = 0;
  for (const PosePairResult& r : results) {
    ++s.pairs;
    errors.push_back(r.pose_error());
    s.precision += r.precision;
    if (r.failed) {
      ++s.failed;
    } else {
      ++ok;
      s.matches += r.num_matches;
      s.seconds_per_pair += r.seconds;
    }
  }
  if (s.pairs == 0) return s;
  const std::vector<double> auc =
      PoseAuc(errors, std::vector<double>(kPoseAucThresholds.begin(), kPoseAucThresholds.end()));
  for (std::size_t i = 0; i < auc.size(); ++i) s.auc[i] = 100.0 * auc[i];
  s.precision = 100.0 * s.precision / s.pairs;
  if (ok > 0) {
    s.matches /= ok;
    s.seconds_per_pair /= ok;
  }
  return s;
}

}  // namespace rcm
