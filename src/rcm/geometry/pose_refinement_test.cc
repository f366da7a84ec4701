#include "rcm/geometry/pose_refinement.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include <opencv2/calib3d.hpp>

#include "rcm/geometry/absolute_pose.h"
#include "rcm/util/check.h"

namespace rcm {
namespace {

const PinholeIntrinsics kCamera{900, 900, 512, 384};

cv::Matx33d Rotation(const cv::Vec3d& w) {
  cv::Matx33d R;
  cv::Rodrigues(w, R);
  return R;
}

struct Camera {
  cv::Matx33d R;
  cv::Vec3d t;
  cv::Vec3d Centre() const { return -(R.t() * t); }
};

// World to camera for a camera at `centre` looking along +z, turned by `w`.
Camera At(const cv::Vec3d& centre, const cv::Vec3d& w) {
  const cv::Matx33d R = Rotation(w);
  return {R, -(R * centre)};
}

bool Project(const Camera& c, const cv::Vec3d& X, cv::Point2d* x) {
  const cv::Vec3d p = c.R * X + c.t;
  if (p[2] <= 0.1) return false;
  *x = {kCamera.fx * p[0] / p[2] + kCamera.cx, kCamera.fy * p[1] / p[2] + kCamera.cy};
  return x->x >= 0 && x->x < 1024 && x->y >= 0 && x->y < 768;
}

double RotationErrorDeg(const cv::Matx33d& a, const cv::Matx33d& b) {
  const cv::Matx33d d = a.t() * b;
  const double c = std::clamp((cv::trace(d) - 1) / 2, -1.0, 1.0);
  return std::acos(c) * 180 / M_PI;
}

// A 10 m facade scene 8-14 m in front of a line of cameras 1 m apart: four
// map views with known poses and the query among them. Each view sees the
// query's points with `noise` px on both sides; a share `outliers` of each
// view's correspondences are random pixels.
struct Scene {
  Camera query;
  std::vector<KnownView> views;
  std::vector<cv::Vec3d> points;
  // The query's 2D-3D correspondences: its pixels (`noise`) and the points
  // as a map would hold them, each off by `map_error` m (per axis).
  std::vector<cv::Point2d> x;
  std::vector<cv::Point3d> X;
};

Scene MakeScene(double noise, double outliers, uint64_t seed, bool views_on_a_line = false,
                double map_error = 0.0) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> n(0, noise);
  Scene s;
  s.query = At({0.5, 0.1, 0}, {0.01, -0.03, 0.02});
  // One draw per statement: the order of a call's arguments is unspecified
  // (gcc and clang differ), and the scene must be the same for both.
  const auto pair = [&](auto& d) {
    const double a = d(rng);
    return cv::Point2d(a, d(rng));
  };
  for (int i = 0; i < 600; ++i) {
    const double x = 5 * u(rng), y = 3 * u(rng);
    s.points.emplace_back(x, y, 11 + 3 * u(rng));
  }
  std::normal_distribution<double> m(0, map_error > 0 ? map_error : 1.0);
  for (const cv::Vec3d& X : s.points) {
    cv::Point2d x;
    if (!Project(s.query, X, &x)) continue;
    s.x.push_back(x + pair(n));
    cv::Vec3d e(0, 0, 0);
    if (map_error > 0) {
      const cv::Point2d exy = pair(m);
      e = {exy.x, exy.y, m(rng)};
    }
    s.X.emplace_back(X[0] + e[0], X[1] + e[1], X[2] + e[2]);
  }
  // Centres off one line, or on the line through the query's along x (a
  // facade walked along): there the views leave the query's place along the
  // line nearly free.
  const std::vector<cv::Vec3d> centres =
      views_on_a_line
          ? std::vector<cv::Vec3d>{{-1.0, 0.1, 0.0}, {-0.5, 0.1, 0.0}, {1.5, 0.1, 0.0}, {2.5, 0.1, 0.0}}
          : std::vector<cv::Vec3d>{{-1.0, 0.0, 0.0}, {0.0, 0.8, 0.2}, {1.5, -0.6, 0.3}, {2.5, 0.5, -0.6}};
  for (const cv::Vec3d& centre : centres) {
    const Camera c = At(centre, {0.0, -0.05 * centre[0], 0.01});
    KnownView v;
    v.intrinsics = kCamera;
    v.R = c.R;
    v.t = c.t;
    int k = 0;
    for (const cv::Vec3d& X : s.points) {
      cv::Point2d xq, xv;
      if (!Project(s.query, X, &xq) || !Project(c, X, &xv)) continue;
      if (k++ % 100 < outliers * 100) {
        const cv::Point2d r = pair(u);
        xq = {512 + 500 * r.x, 384 + 380 * r.y};
      } else {
        xq += pair(n);
        xv += pair(n);
      }
      v.query_points.push_back(xq);
      v.view_points.push_back(xv);
    }
    s.views.push_back(v);
  }
  return s;
}

TEST(PoseRefinement, RefinesAPerturbedStartToTheTruePose) {
  for (uint64_t seed : {1, 2, 3}) {
    const Scene s = MakeScene(0.3, 0.2, seed);
    // A start 4 cm and 0.15 deg off, as a P3P pose from imprecise points is.
    const cv::Matx33d R0 = Rotation({0.0015, -0.0015, 0.001}) * s.query.R;
    const cv::Vec3d t0 = s.query.t + cv::Vec3d(0.03, -0.02, 0.02);
    const KnownViewRefinementResult r = RefinePoseWithKnownViews(R0, t0, kCamera, {}, {}, s.views);
    ASSERT_TRUE(r.success) << r.failure;
    EXPECT_EQ(r.views, 4);
    const Camera got{r.R, r.t};
    // As near as the noise lets the epipolar constraints fix it (from the
    // true pose the fit moves 1-6 mm too).
    EXPECT_LT(cv::norm(got.Centre() - s.query.Centre()), 0.01) << "seed " << seed;
    EXPECT_LT(RotationErrorDeg(r.R, s.query.R), 0.05) << "seed " << seed;
    EXPECT_LT(r.final_median_error, r.initial_median_error);
    EXPECT_LT(r.final_median_error, 0.5);
  }
}

double CentreError(const Scene& s, const cv::Matx33d& R, const cv::Vec3d& t) {
  return cv::norm(Camera{R, t}.Centre() - s.query.Centre());
}

// The map's point error goes into PnP's pose; with the views' pairs beside
// the points the pose is nearer the truth. Views off a line fix it for every
// scene; views on a line with the query (the pairs alone fix that badly) on
// average, not in each scene (20 scenes: some stay as far off as PnP).
TEST(PoseRefinement, TheViewsTakeTheMapsPointErrorOutOfThePose) {
  constexpr int kScenes = 20;
  for (const bool line : {false, true}) {
    double pnp_centre = 0, refined_centre = 0, pnp_rotation = 0, refined_rotation = 0;
    for (uint64_t seed = 1; seed <= kScenes; ++seed) {
      const Scene s = MakeScene(0.3, 0.2, seed, line, 0.03);
      const AbsolutePoseResult pnp = EstimateAbsolutePose(s.x, s.X, kCamera);
      ASSERT_TRUE(pnp.success) << pnp.failure;
      std::vector<cv::Point2d> x;
      std::vector<cv::Point3d> X;
      for (size_t i = 0; i < s.x.size(); ++i) {
        if (pnp.inliers[i]) x.push_back(s.x[i]), X.push_back(s.X[i]);
      }
      const KnownViewRefinementResult r =
          RefinePoseWithKnownViews(pnp.R, pnp.t, kCamera, x, X, s.views);
      ASSERT_TRUE(r.success) << r.failure;
      EXPECT_EQ(r.views, 4);
      const double pc = CentreError(s, pnp.R, pnp.t), rc = CentreError(s, r.R, r.t);
      const double pr = RotationErrorDeg(pnp.R, s.query.R), rr = RotationErrorDeg(r.R, s.query.R);
      pnp_centre += pc, refined_centre += rc, pnp_rotation += pr, refined_rotation += rr;
      if (!line) {
        EXPECT_LT(rc, pc) << "seed " << seed;
        EXPECT_LT(rr, pr) << "seed " << seed;
      }
    }
    // 3 cm map error: PnP 2.4 cm and 0.11 deg on average; the refinement
    // 0.5 cm and 0.02 deg with views off a line, 1.0 cm and 0.04 deg on one.
    EXPECT_LT(refined_centre, (line ? 0.6 : 0.3) * pnp_centre) << "views on a line: " << line;
    EXPECT_LT(refined_rotation, (line ? 0.6 : 0.3) * pnp_rotation) << "views on a line: " << line;
    EXPECT_LT(refined_centre / kScenes, line ? 0.015 : 0.008) << "views on a line: " << line;
  }
}

TEST(PoseRefinement, TheTruePoseStaysWhereItIs) {
  const Scene s = MakeScene(0.0, 0.0, 4);
  const KnownViewRefinementResult r = RefinePoseWithKnownViews(s.query.R, s.query.t, kCamera, {}, {}, s.views);
  ASSERT_TRUE(r.success) << r.failure;
  EXPECT_LT(cv::norm(Camera{r.R, r.t}.Centre() - s.query.Centre()), 1e-6);
  EXPECT_LT(r.final_median_error, 1e-6);
}

TEST(PoseRefinement, OneViewLeavesTheScaleFreeAndIsRefused) {
  Scene s = MakeScene(0.3, 0.0, 5);
  s.views.resize(1);
  // With 2D-3D points one view is enough.
  EXPECT_TRUE(RefinePoseWithKnownViews(s.query.R, s.query.t, kCamera, s.x, s.X, s.views).success);
  const cv::Vec3d t0 = s.query.t + cv::Vec3d(0.03, 0, 0);
  const KnownViewRefinementResult r = RefinePoseWithKnownViews(s.query.R, t0, kCamera, {}, {}, s.views);
  EXPECT_FALSE(r.success);
  EXPECT_NE(r.failure.find("fewer than two views"), std::string::npos) << r.failure;
  EXPECT_EQ(r.t, t0);  // the start, untouched
  // Views whose correspondences are all far from their epipolar lines do not count.
  Scene far = MakeScene(0.3, 0.0, 6);
  const KnownViewRefinementResult f = RefinePoseWithKnownViews(
      Rotation({0.2, 0, 0}) * far.query.R, far.query.t, kCamera, {}, {}, far.views);
  EXPECT_FALSE(f.success);
}

TEST(PoseRefinement, BadInputIsNamed) {
  Scene s = MakeScene(0.3, 0.0, 7);
  s.views[2].view_points.pop_back();
  try {
    RefinePoseWithKnownViews(s.query.R, s.query.t, kCamera, {}, {}, s.views);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("view 2"), std::string::npos) << e.what();
  }
  Scene nan = MakeScene(0.3, 0.0, 8);
  nan.views[1].query_points[3].x = std::nan("");
  EXPECT_THROW(RefinePoseWithKnownViews(nan.query.R, nan.query.t, kCamera, {}, {}, nan.views), Error);
  Scene zero = MakeScene(0.3, 0.0, 9);
  zero.views[0].intrinsics.fx = 0;
  EXPECT_THROW(RefinePoseWithKnownViews(zero.query.R, zero.query.t, kCamera, {}, {}, zero.views), Error);
  KnownViewRefinementOptions o;
  o.max_error = -1;
  EXPECT_THROW(RefinePoseWithKnownViews(s.query.R, s.query.t, kCamera, {}, {}, {}, o), Error);
}

}  // namespace
}  // namespace rcm
