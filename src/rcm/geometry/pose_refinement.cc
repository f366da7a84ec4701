#include "rcm/geometry/pose_refinement.h"

#include <algorithm>
#include <array>
#include <cmath>

#include <opencv2/calib3d.hpp>

#include "rcm/geometry/epipolar.h"
#include "rcm/geometry/internal.h"
#include "rcm/util/check.h"

namespace rcm {

void KnownViewRefinementOptions::Check() const {
  RCM_CHECK(max_error > 0 && std::isfinite(max_error),
            "pose refinement: max_error must be > 0, got ", max_error);
  RCM_CHECK(loss_scale > 0 && std::isfinite(loss_scale),
            "pose refinement: loss_scale must be > 0, got ", loss_scale);
  RCM_CHECK(min_view_pairs >= 1,
            "pose refinement: min_view_pairs must be >= 1, got ",
            min_view_pairs);
  RCM_CHECK(max_iterations >= 1, "pose refinement: max_iterations must be >= 1, got ",
            max_iterations);
}

namespace {

cv::Matx33d Exp(const cv::Vec3d& w) {
  cv::Matx33d R;
  cv::Rodrigues(w, R);
  return R;
}

// One view's pairs prepared for the cost.
struct View {
  cv::Matx33d R;
  cv::Vec3d t;
  cv::Matx33d K;
  std::vector<cv::Vec3d> xq, xv;  // homogeneous pixels
};

// The signed Sampson distance (px) of each correspondence of `v` for the
// query pose (R, t), appended to `out`. Signed, unlike SampsonErrors
// (epipolar.h), so that least squares sees a smooth residual.
void SampsonDistances(const cv::Matx33d& R, const cv::Vec3d& t, const cv::Matx33d& Kq,
                      const View& v, std::vector<double>* out) {
  // View to query: x_q = Rqv·x_v + tqv.
  const cv::Matx33d Rqv = R * v.R.t();
  const cv::Vec3d tqv = t - Rqv * v.t;
  const cv::Matx33d F = FundamentalFromPose(v.K, Kq, Rqv, tqv);
  for (size_t i = 0; i < v.xq.size(); ++i) {
    const cv::Vec3d Fx = F * v.xv[i];
    const cv::Vec3d Ftx = F.t() * v.xq[i];
    const double num = v.xq[i].dot(Fx);
    const double den = Fx[0] * Fx[0] + Fx[1] * Fx[1] + Ftx[0] * Ftx[0] + Ftx[1] * Ftx[1];
    out->push_back(den > 0 ? num / std::sqrt(den) : 0.0);
  }
}

// The residuals (px): the views' pairs' Sampson distances, then the 2D-3D
// points' reprojection errors in x and y.
struct Cost {
  const cv::Matx33d& Kq;
  const std::vector<cv::Point2d>& x;
  const std::vector<cv::Point3d>& X;
  const std::vector<View>& views;

  std::vector<double> Residuals(const cv::Matx33d& R, const cv::Vec3d& t) const {
    std::vector<double> r;
    r.reserve(2 * x.size());
    for (const View& v : views) SampsonDistances(R, t, Kq, v, &r);
    for (size_t i = 0; i < x.size(); ++i) {
      const cv::Vec3d c = R * cv::Vec3d(X[i].x, X[i].y, X[i].z) + t;
      // Behind the camera: a large residual rather than a division by ~0.
      const double z = std::max(c[2], 1e-9);
      r.push_back(Kq(0, 0) * c[0] / z + Kq(0, 2) - x[i].x);
      r.push_back(Kq(1, 1) * c[1] / z + Kq(1, 2) - x[i].y);
    }
    return r;
  }
};

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  for (double& x : v) x = std::abs(x);
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

double RobustCost(const std::vector<double>& r, double s) {
  double c = 0;
  for (const double x : r) c += s * s * std::log1p((x / s) * (x / s));
  return c;
}

// The views' pairs within `max_error` of their epipolar lines for
// the pose (R, t), views with fewer than `min_view` left out.
std::vector<View> Select(const std::vector<View>& views, const cv::Matx33d& R, const cv::Vec3d& t,
                         const cv::Matx33d& Kq, double max_error, int min_view) {
  std::vector<View> used;
  std::vector<double> d;
  for (const View& v : views) {
    d.clear();
    SampsonDistances(R, t, Kq, v, &d);
    View kept{v.R, v.t, v.K, {}, {}};
    for (size_t i = 0; i < d.size(); ++i) {
      if (std::abs(d[i]) > max_error) continue;
      kept.xq.push_back(v.xq[i]);
      kept.xv.push_back(v.xv[i]);
    }
    if (static_cast<int>(kept.xq.size()) >= min_view) used.push_back(std::move(kept));
  }
  return used;
}

// Levenberg-Marquardt on the Cauchy cost of `cost` from (R, t), in place;
// returns the iterations run.
int Minimise(const Cost& cost, double s, int max_iterations, cv::Matx33d* R_io, cv::Vec3d* t_io) {
  cv::Matx33d& R = *R_io;
  cv::Vec3d& t = *t_io;
  std::vector<double> r = cost.Residuals(R, t);
  double current = RobustCost(r, s);
  double lambda = 1e-3;
  // Finite-difference steps: radians, and a share of the translation's size.
  const double hr = 1e-6, ht = 1e-6 * std::max(1.0, cv::norm(t));
  int it = 0;
  bool converged = false;
  for (; it < max_iterations && !converged; ++it) {
    // Jacobian of the residuals in (rotation increment, translation increment).
    std::vector<std::array<double, 6>> J(r.size());
    for (int p = 0; p < 6; ++p) {
      cv::Vec3d w(0, 0, 0), dt(0, 0, 0);
      const double h = p < 3 ? hr : ht;
      (p < 3 ? w[p] : dt[p - 3]) = h;
      const auto rp = cost.Residuals(Exp(w) * R, t + dt);
      const auto rm = cost.Residuals(Exp(-w) * R, t - dt);
      for (size_t i = 0; i < r.size(); ++i) J[i][p] = (rp[i] - rm[i]) / (2 * h);
    }
    // Iteratively reweighted normal equations (Cauchy weights).
    cv::Matx66d A = cv::Matx66d::zeros();
    cv::Vec6d b(0, 0, 0, 0, 0, 0);
    for (size_t i = 0; i < r.size(); ++i) {
      const double wgt = 1.0 / (1.0 + (r[i] / s) * (r[i] / s));
      for (int p = 0; p < 6; ++p) {
        b[p] -= wgt * J[i][p] * r[i];
        for (int q = 0; q < 6; ++q) A(p, q) += wgt * J[i][p] * J[i][q];
      }
    }
    bool improved = false;
    for (int attempt = 0; attempt < 10 && !improved; ++attempt) {
      cv::Matx66d Ad = A;
      for (int p = 0; p < 6; ++p) Ad(p, p) += lambda * std::max(A(p, p), 1e-12);
      cv::Vec6d delta;
      if (!cv::solve(Ad, b, delta, cv::DECOMP_CHOLESKY)) {
        lambda *= 10;
        continue;
      }
      const cv::Matx33d Rn = Exp(cv::Vec3d(delta[0], delta[1], delta[2])) * R;
      const cv::Vec3d tn = t + cv::Vec3d(delta[3], delta[4], delta[5]);
      std::vector<double> rn = cost.Residuals(Rn, tn);
      const double next = RobustCost(rn, s);
      if (next < current) {
        converged = current - next <= 1e-12 * current;
        R = Rn, t = tn, r = std::move(rn);
        current = next;
        improved = true;
        lambda = std::max(lambda / 10, 1e-9);
      } else {
        lambda *= 10;
      }
    }
    if (!improved) break;
  }
  return it;
}

size_t Count(const std::vector<View>& views) {
  size_t n = 0;
  for (const View& v : views) n += v.xq.size();
  return n;
}

}  // namespace

KnownViewRefinementResult RefinePoseWithKnownViews(
    const cv::Matx33d& R0, const cv::Vec3d& t0, const PinholeIntrinsics& query_intrinsics,
    const std::vector<cv::Point2d>& points2d, const std::vector<cv::Point3d>& points3d,
    const std::vector<KnownView>& views, const KnownViewRefinementOptions& options) {
  options.Check();
  internal::CheckPinholeIntrinsics(query_intrinsics, "pose refinement: the query's");
  internal::CheckCorrespondences2D3D(points2d, points3d, "pose refinement: 2D-3D");
  const cv::Matx33d Kq = internal::CameraMatrix(query_intrinsics);
  KnownViewRefinementResult result;
  result.R = R0;
  result.t = t0;
  std::vector<View> all;
  for (size_t j = 0; j < views.size(); ++j) {
    const KnownView& kv = views[j];
    const std::string where = "pose refinement: view " + std::to_string(j);
    internal::CheckCorrespondences(kv.query_points, kv.view_points, where.c_str());
    internal::CheckPinholeIntrinsics(kv.intrinsics, where + "'s");
    View v{kv.R, kv.t, internal::CameraMatrix(kv.intrinsics), {}, {}};
    for (size_t i = 0; i < kv.query_points.size(); ++i) {
      v.xq.emplace_back(kv.query_points[i].x, kv.query_points[i].y, 1.0);
      v.xv.emplace_back(kv.view_points[i].x, kv.view_points[i].y, 1.0);
    }
    all.push_back(std::move(v));
  }
  const auto select = [&](const cv::Matx33d& R, const cv::Vec3d& t) {
    return Select(all, R, t, Kq, options.max_error, options.min_view_pairs);
  };
  // Enough to fix the pose: two views, or one with the 2D-3D points.
  const size_t needed = points2d.size() >= 3 ? 1 : 2;
  cv::Matx33d R = R0;
  cv::Vec3d t = t0;
  std::vector<View> used = select(R, t);
  result.views = static_cast<int>(used.size());
  result.pairs = static_cast<int>(Count(used));
  if (used.size() < needed) {
    result.failure = (needed == 2 ? "fewer than two views with " : "no view with ") +
                     std::to_string(options.min_view_pairs) + " pairs within " +
                     std::to_string(options.max_error) + " px of their epipolar lines";
    return result;
  }
  // The pairs' distances alone (the points' reprojection errors not computed).
  const auto pair_median = [&](const std::vector<View>& u) {
    std::vector<double> d;
    for (const View& v : u) SampsonDistances(R, t, Kq, v, &d);
    return Median(d);
  };
  result.initial_median_error = pair_median(used);
  // The pairs chosen again at each result until the choice stays (as many
  // pairs in as many views): a start that is off leaves out true pairs, and
  // a fit to the rest leans to it.
  for (int round = 0; round < 5; ++round) {
    const Cost cost{Kq, points2d, points3d, used};
    result.iterations += Minimise(cost, options.loss_scale, options.max_iterations, &R, &t);
    std::vector<View> next = select(R, t);
    if (next.size() < needed) break;  // keep the last fit
    const bool same = next.size() == used.size() && Count(next) == Count(used);
    used = std::move(next);
    if (same) break;
  }
  result.views = static_cast<int>(used.size());
  result.pairs = static_cast<int>(Count(used));
  result.final_median_error = pair_median(used);
  result.R = R;
  result.t = t;
  result.success = true;
  return result;
}

}  // namespace rcm
