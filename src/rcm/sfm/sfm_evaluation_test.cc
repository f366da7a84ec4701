// Evaluation against ground-truth cameras on models written by the test:
// a known similarity is undone exactly, an outlier camera does not spoil the
// alignment, rotation errors are measured in the ground truth's frame.
#include "rcm/sfm/sfm_evaluation.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>

#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

Mat3 Multiply(const Mat3& a, const Mat3& b) {
  Mat3 c{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) c[i][j] += a[i][k] * b[k][j];
  return c;
}
Mat3 Transpose(const Mat3& a) {
  Mat3 t{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) t[i][j] = a[j][i];
  return t;
}
// Quaternion (w, x, y, z) of a rotation matrix (trace > -1 cases suffice here).
std::array<double, 4> ToQuaternion(const Mat3& R) {
  const double w = std::sqrt(std::max(0.0, 1 + R[0][0] + R[1][1] + R[2][2])) / 2;
  return {w, (R[2][1] - R[1][2]) / (4 * w), (R[0][2] - R[2][0]) / (4 * w),
          (R[1][0] - R[0][1]) / (4 * w)};
}

struct Scene {
  std::vector<std::string> names;
  std::vector<CameraPose> poses;  // ground truth
};

Scene MakeScene() {
  Scene s;
  for (int i = 0; i < 8; ++i) {
    const double a = 0.2 * i;
    CameraPose p;
    p.R = QuaternionToRotation(std::cos(a / 2), 0.1, std::sin(a / 2), 0.05);
    const Vec3 centre = {3.0 * std::cos(a), 0.3 * i, 3.0 * std::sin(a)};
    for (int r = 0; r < 3; ++r) {
      p.t[r] = 0;
      for (int k = 0; k < 3; ++k) p.t[r] -= p.R[r][k] * centre[k];
    }
    s.names.push_back("img" + std::to_string(i) + ".png");
    s.poses.push_back(p);
  }
  return s;
}

void WriteGroundTruth(const fs::path& path, const Scene& s) {
  std::ofstream out(path);
  out << "# NAME WIDTH HEIGHT FX FY CX CY QW QX QY QZ TX TY TZ\n" << std::setprecision(17);
  for (size_t i = 0; i < s.names.size(); ++i) {
    const auto q = ToQuaternion(s.poses[i].R);
    out << s.names[i] << " 640 480 500 500 320 240 " << q[0] << " " << q[1] << " " << q[2] << " "
        << q[3] << " " << s.poses[i].t[0] << " " << s.poses[i].t[1] << " " << s.poses[i].t[2]
        << "\n";
  }
}

// The scene in another frame: X' = s·R·X + t, i.e. the model COLMAP would
// produce up to a similarity; camera `outlier` (if >= 0) moved by 2 m.
void WriteModel(const fs::path& dir, const Scene& s, const Similarity& T, int outlier = -1) {
  fs::create_directories(dir);
  std::ofstream(dir / "cameras.txt") << "# Camera list\n1 PINHOLE 640 480 500 500 320 240\n";
  std::ofstream im(dir / "images.txt");
  im << std::setprecision(17) << "# Image list\n";
  for (size_t i = 0; i < s.names.size(); ++i) {
    // x = R·X + t = R·(Rtᵀ(X' − t_T)/s) + t: R' = R·R_Tᵀ, t' = s·t − R'·t_T (scaled model).
    const Mat3 Rp = Multiply(s.poses[i].R, Transpose(T.R));
    Vec3 tp{};
    for (int r = 0; r < 3; ++r) {
      tp[r] = T.s * s.poses[i].t[r];
      for (int k = 0; k < 3; ++k) tp[r] -= Rp[r][k] * T.t[k];
    }
    if (static_cast<int>(i) == outlier) tp[0] += 2.0 * T.s;
    const auto q = ToQuaternion(Rp);
    im << i + 1 << " " << q[0] << " " << q[1] << " " << q[2] << " " << q[3] << " " << tp[0] << " "
       << tp[1] << " " << tp[2] << " 1 " << s.names[i] << "\n10 20 1 30 40 -1\n";
  }
  std::ofstream(dir / "points3D.txt") << "# 3D points\n1 0 0 0 255 255 255 0.5 1 0 2 0\n"
                                         "2 1 1 1 0 0 0 1.5 1 1 2 1 3 0\n";
}

Similarity Known() {
  Similarity T;
  T.s = 0.37;
  T.R = QuaternionToRotation(0.9, 0.2, -0.3, 0.1);
  T.t = {1.5, -2.0, 0.7};
  return T;
}

TEST(SfmEvaluation, UndoesAKnownSimilarityExactly) {
  const auto dir = testing::TempDir("sfm_eval");
  const Scene s = MakeScene();
  WriteGroundTruth(dir / "cameras_gt.txt", s);
  WriteModel(dir / "sparse", s, Known());
  const SfmEvaluation e = EvaluateSfm(dir, dir / "cameras_gt.txt");  // OUTPUT/sparse found
  EXPECT_EQ(e.images, 8);
  EXPECT_EQ(e.registered, 8);
  EXPECT_LT(e.position_error_max_m, 1e-9);
  EXPECT_LT(e.rotation_error_max_deg, 1e-6);
  EXPECT_EQ(e.points, 2);
  EXPECT_DOUBLE_EQ(e.track_length_mean, 2.5);
  EXPECT_DOUBLE_EQ(e.reprojection_error_mean_px, 1.0);
  const auto j = ToJson(e);
  for (const char* key : {"images", "registered", "position_error_median_m", "position_error_max_m",
                          "rotation_error_median_deg", "rotation_error_max_deg", "points",
                          "track_length_mean", "reprojection_error_mean_px"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  const cv::Mat picture = DrawSfmTopView(e, "test");
  EXPECT_EQ(picture.rows, 900);
}

TEST(SfmEvaluation, AnOutlierCameraDoesNotSpoilTheAlignment) {
  const auto dir = testing::TempDir("sfm_eval_outlier");
  const Scene s = MakeScene();
  WriteGroundTruth(dir / "gt.txt", s);
  WriteModel(dir / "model", s, Known(), /*outlier=*/3);
  const SfmEvaluation e = EvaluateSfm(dir / "model", dir / "gt.txt");
  EXPECT_EQ(e.alignment_inliers, 7);
  EXPECT_LT(e.position_error_median_m, 1e-9);
  EXPECT_GT(e.position_error_max_m, 1.0);  // the moved camera, measured in metres of the truth
}

TEST(SfmEvaluation, UnregisteredImagesAndBadFiles) {
  const auto dir = testing::TempDir("sfm_eval_bad");
  Scene s = MakeScene();
  WriteGroundTruth(dir / "gt.txt", s);
  Scene part = s;
  part.names.resize(2);
  part.poses.resize(2);
  WriteModel(dir / "model", part, Known());
  const SfmEvaluation e = EvaluateSfm(dir / "model", dir / "gt.txt");
  EXPECT_EQ(e.registered, 2);
  EXPECT_EQ(e.unregistered.size(), 6u);
  EXPECT_TRUE(std::isinf(e.position_error_median_m));  // < 3 cameras: no alignment
  EXPECT_TRUE(ToJson(e)["position_error_median_m"].is_null());
  std::ofstream(dir / "bad_gt.txt") << "img0.png 640 480 500\n";
  testing::ExpectError([&] { EvaluateSfm(dir / "model", dir / "bad_gt.txt"); },
                       "bad_gt.txt line 1: 4 fields, expected 14");
  testing::ExpectError([&] { EvaluateSfm(dir / "nothing", dir / "gt.txt"); }, "does not exist");
}

TEST(SfmEvaluation, FitSimilarityRefusesDegenerateSets) {
  testing::ExpectError([] { FitSimilarity({{0, 0, 0}, {1, 1, 1}}, {{0, 0, 0}, {1, 1, 1}}); },
                       ">= 3 point pairs");
  testing::ExpectError(
      [] { FitSimilarity({{0, 0, 0}, {1, 0, 0}, {2, 0, 0}}, {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}}); },
      "not all on a line");
}

// Cameras along one line, each turned differently: their centres alone fix
// no rotation about the line, their orientations do.
TEST(SfmEvaluation, PosesAlignCamerasOnALine) {
  std::vector<CameraPose> gt, model;
  const Mat3 Ra = QuaternionToRotation(0.9, 0.2, -0.3, 0.1);  // model -> truth
  const double s = 0.5;
  const Vec3 shift = {1, -2, 3};
  for (int i = 0; i < 5; ++i) {
    CameraPose g;
    g.R = QuaternionToRotation(1, 0.1 * i, -0.05 * i, 0.02);
    const Vec3 c = {2.0 * i, 0.0, 0.0};
    for (int r = 0; r < 3; ++r) {
      g.t[r] = 0;
      for (int k = 0; k < 3; ++k) g.t[r] -= g.R[r][k] * c[k];
    }
    gt.push_back(g);
    // The same camera in the model's frame: X_truth = s·Ra·X_model + shift.
    CameraPose m;
    m.R = Multiply(g.R, Ra);
    const Mat3 RaT = Transpose(Ra);
    Vec3 cm{};
    for (int r = 0; r < 3; ++r) {
      for (int k = 0; k < 3; ++k) cm[r] += RaT[r][k] * (c[k] - shift[k]) / s;
    }
    for (int r = 0; r < 3; ++r) {
      m.t[r] = 0;
      for (int k = 0; k < 3; ++k) m.t[r] -= m.R[r][k] * cm[k];
    }
    model.push_back(m);
  }
  const RobustSimilarity r = FitSimilarityFromPoses(model, gt);
  EXPECT_NEAR(r.transform.s, s, 1e-9);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(r.transform.t[i], shift[i], 1e-9);
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(r.transform.R[i][j], Ra[i][j], 1e-9);
  }
  EXPECT_EQ(std::count(r.inliers.begin(), r.inliers.end(), true), 5);
  testing::ExpectError([&] { FitSimilarityFromPoses({model[0]}, {gt[0]}); }, "needs 2, got 1");
}

}  // namespace
}  // namespace rcm
