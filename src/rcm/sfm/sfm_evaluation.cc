#include "rcm/sfm/sfm_evaluation.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <limits>
#include <map>
#include <numeric>
#include <random>
#include <sstream>

#include <opencv2/imgproc.hpp>

#include "rcm/util/check.h"

namespace rcm {

namespace fs = std::filesystem;

namespace {

double RotationAngleDeg(const cv::Matx33d& a, const cv::Matx33d& b) {
  const cv::Matx33d d = a * b.t();
  const double c = std::clamp((cv::trace(d) - 1) / 2, -1.0, 1.0);
  return std::acos(c) * 180.0 / M_PI;
}
}  // namespace

cv::Matx33d ToMatx(const Mat3& m) {
  cv::Matx33d c;
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k) c(i, k) = m[i][k];
  return c;
}

Mat3 FromMatx(const cv::Matx33d& c) {
  Mat3 m;
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k) m[i][k] = c(i, k);
  return m;
}

double MedianOrInfinity(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::infinity();
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

Vec3 Similarity::Apply(const Vec3& x) const {
  Vec3 y{};
  for (int i = 0; i < 3; ++i) {
    y[i] = t[i];
    for (int k = 0; k < 3; ++k) y[i] += s * R[i][k] * x[k];
  }
  return y;
}

Similarity FitSimilarity(const std::vector<Vec3>& src, const std::vector<Vec3>& dst) {
  RCM_CHECK(src.size() == dst.size() && src.size() >= 3,
            "a similarity needs >= 3 point pairs, got ", src.size());
  const double n = static_cast<double>(src.size());
  cv::Vec3d ms(0, 0, 0), md(0, 0, 0);
  for (size_t i = 0; i < src.size(); ++i) {
    ms += cv::Vec3d(src[i][0], src[i][1], src[i][2]) / n;
    md += cv::Vec3d(dst[i][0], dst[i][1], dst[i][2]) / n;
  }
  cv::Matx33d cov = cv::Matx33d::zeros();
  double var = 0;
  for (size_t i = 0; i < src.size(); ++i) {
    const cv::Vec3d a = cv::Vec3d(src[i][0], src[i][1], src[i][2]) - ms;
    const cv::Vec3d b = cv::Vec3d(dst[i][0], dst[i][1], dst[i][2]) - md;
    cov += b * a.t() * (1.0 / n);
    var += a.dot(a) / n;
  }
  RCM_CHECK(var > 0, "a similarity needs points that are not all equal");
  cv::Matx33d U, Vt;
  cv::Matx31d w;
  cv::SVD::compute(cov, w, U, Vt);
  RCM_CHECK(w(1) > 1e-12 * std::max(1.0, w(0)), "a similarity needs points not all on a line");
  cv::Matx33d S = cv::Matx33d::eye();
  if (cv::determinant(U) * cv::determinant(Vt) < 0) S(2, 2) = -1;
  const cv::Matx33d R = U * S * Vt;
  const double s = (w(0) * S(0, 0) + w(1) * S(1, 1) + w(2) * S(2, 2)) / var;
  const cv::Vec3d t = md - s * (R * ms);
  Similarity out;
  out.s = s;
  out.R = FromMatx(R);
  out.t = {t[0], t[1], t[2]};
  return out;
}

RobustSimilarity FitSimilarityRobust(const std::vector<Vec3>& src, const std::vector<Vec3>& dst) {
  const int n = static_cast<int>(src.size());
  RCM_CHECK(n >= 3 && dst.size() == src.size(), "a similarity needs >= 3 point pairs, got ", n);
  std::vector<std::array<int, 3>> sets;
  const int64_t triples = static_cast<int64_t>(n) * (n - 1) * (n - 2) / 6;
  if (triples <= 2000) {
    for (int a = 0; a < n; ++a)
      for (int b = a + 1; b < n; ++b)
        for (int c = b + 1; c < n; ++c) sets.push_back({a, b, c});
  } else {
    std::mt19937 rng(0);
    std::uniform_int_distribution<int> pick(0, n - 1);
    while (sets.size() < 2000) {
      std::array<int, 3> s = {pick(rng), pick(rng), pick(rng)};
      if (s[0] != s[1] && s[1] != s[2] && s[0] != s[2]) sets.push_back(s);
    }
  }
  auto residuals = [&](const Similarity& T) {
    std::vector<double> r(n);
    for (int i = 0; i < n; ++i) r[i] = Distance(T.Apply(src[i]), dst[i]);
    return r;
  };
  double best = std::numeric_limits<double>::infinity();
  Similarity best_t;
  for (const auto& s : sets) {
    Similarity T;
    try {
      T = FitSimilarity({src[s[0]], src[s[1]], src[s[2]]}, {dst[s[0]], dst[s[1]], dst[s[2]]});
    } catch (const Error&) {
      continue;  // degenerate minimal set
    }
    auto r = residuals(T);
    for (double& v : r) v *= v;
    const double med = MedianOrInfinity(r);
    if (med < best) best = med, best_t = T;
  }
  RCM_CHECK(std::isfinite(best), "no three camera centres span a plane: cannot align");
  const double threshold = std::max(2.5 * 1.4826 * std::sqrt(best), 1e-9);
  const auto r = residuals(best_t);
  RobustSimilarity out;
  out.inliers.resize(n);
  std::vector<Vec3> s_in, d_in;
  for (int i = 0; i < n; ++i) {
    out.inliers[i] = r[i] <= threshold;
    if (out.inliers[i]) s_in.push_back(src[i]), d_in.push_back(dst[i]);
  }
  out.transform = best_t;
  if (s_in.size() >= 3) {
    try {
      out.transform = FitSimilarity(s_in, d_in);
    } catch (const Error&) {
    }
  }
  return out;
}

RobustSimilarity FitSimilarityFromPoses(const std::vector<CameraPose>& src,
                                        const std::vector<CameraPose>& dst) {
  RCM_CHECK(src.size() == dst.size(), "FitSimilarityFromPoses: ", src.size(), " and ",
            dst.size(), " cameras");
  const int n = static_cast<int>(src.size());
  RCM_CHECK(n >= 2, "aligning cameras by their poses needs 2, got ", n);
  // X_dst = s·Ra·X_src + t makes R_src = R_dst·Ra: each camera's Ra.
  std::vector<cv::Matx33d> ra(n);
  for (int i = 0; i < n; ++i) ra[i] = ToMatx(dst[i].R).t() * ToMatx(src[i].R);
  int best = 0, best_count = -1;
  for (int i = 0; i < n; ++i) {
    int count = 0;
    for (int j = 0; j < n; ++j) count += RotationAngleDeg(ra[i], ra[j]) <= 5.0;
    if (count > best_count) best = i, best_count = count;
  }
  std::vector<bool> in(n, false);
  cv::Matx33d sum = cv::Matx33d::zeros();
  for (int j = 0; j < n; ++j) {
    if (RotationAngleDeg(ra[best], ra[j]) <= 5.0) in[j] = true, sum += ra[j];
  }
  // The rotation nearest the sum (chordal L2 mean).
  cv::Mat w, u, vt;
  cv::SVD::compute(cv::Mat(sum), w, u, vt);
  cv::Matx33d R = cv::Matx33d(cv::Mat(u * vt));
  if (cv::determinant(R) < 0) {
    cv::Mat d = cv::Mat::eye(3, 3, CV_64F);
    d.at<double>(2, 2) = -1;
    R = cv::Matx33d(cv::Mat(u * d * vt));
  }
  // Scale and translation on the centres, given R.
  auto fit = [&](const std::vector<bool>& use, double* s, cv::Vec3d* t) {
    cv::Vec3d ms(0, 0, 0), md(0, 0, 0);
    int m = 0;
    for (int i = 0; i < n; ++i) {
      if (!use[i]) continue;
      const Vec3 a = src[i].Centre(), b = dst[i].Centre();
      ms += R * cv::Vec3d(a[0], a[1], a[2]);
      md += cv::Vec3d(b[0], b[1], b[2]);
      ++m;
    }
    ms *= 1.0 / m, md *= 1.0 / m;
    double num = 0, den = 0;
    for (int i = 0; i < n; ++i) {
      if (!use[i]) continue;
      const Vec3 a = src[i].Centre(), b = dst[i].Centre();
      const cv::Vec3d x = R * cv::Vec3d(a[0], a[1], a[2]) - ms, y = cv::Vec3d(b[0], b[1], b[2]) - md;
      num += x.dot(y), den += x.dot(x);
    }
    *s = den > 0 ? num / den : 1.0;
    *t = md - *s * ms;
  };
  double s = 1;
  cv::Vec3d t;
  fit(in, &s, &t);
  std::vector<double> residual(n);
  auto residuals = [&] {
    std::vector<double> used;
    for (int i = 0; i < n; ++i) {
      const Vec3 a = src[i].Centre(), b = dst[i].Centre();
      const cv::Vec3d x = s * (R * cv::Vec3d(a[0], a[1], a[2])) + t;
      residual[i] = cv::norm(x - cv::Vec3d(b[0], b[1], b[2]));
      if (in[i]) used.push_back(residual[i]);
    }
    return MedianOrInfinity(used);
  };
  const double bound = std::max(3 * residuals(), 1e-3);
  std::vector<bool> kept = in;
  int kept_count = 0;
  for (int i = 0; i < n; ++i) kept[i] = in[i] && residual[i] <= bound, kept_count += kept[i];
  if (kept_count >= 2) {
    fit(kept, &s, &t);
    in = kept;
  }
  RobustSimilarity r;
  r.transform.s = s;
  r.transform.R = FromMatx(R);
  r.transform.t = {t[0], t[1], t[2]};
  r.inliers = in;
  return r;
}

SfmEvaluation EvaluateSfm(const fs::path& model_dir_in, const fs::path& ground_truth) {
  const fs::path model_dir = ColmapModelFolder(model_dir_in);
  const auto gt = ReadGroundTruthCameras(ground_truth);
  const ColmapModel model = ReadColmapTextModel(model_dir);
  std::map<std::string, const ColmapImage*> by_name;
  for (const auto& im : model.images) by_name[im.name] = &im;
  SfmEvaluation e;
  e.images = static_cast<int>(gt.size());
  std::vector<Vec3> src, dst;
  std::vector<const GroundTruthCamera*> matched;
  for (const auto& g : gt) {
    e.gt_centres.push_back(g.pose.Centre());
    const auto it = by_name.find(g.name);
    if (it == by_name.end()) {
      e.unregistered.push_back(g.name);
      continue;
    }
    src.push_back(it->second->pose.Centre());
    dst.push_back(g.pose.Centre());
    matched.push_back(&g);
  }
  e.registered = static_cast<int>(matched.size());
  e.points = static_cast<int>(model.points.size());
  double tracks = 0, errors = 0;
  for (const auto& p : model.points) tracks += p.track, errors += p.error;
  e.track_length_mean = e.points ? tracks / e.points : 0;
  e.reprojection_error_mean_px = e.points ? errors / e.points : 0;
  const double inf = std::numeric_limits<double>::infinity();
  e.position_error_median_m = e.position_error_max_m = inf;
  e.rotation_error_median_deg = e.rotation_error_max_deg = inf;
  if (e.registered < 3) return e;
  const RobustSimilarity align = FitSimilarityRobust(src, dst);
  e.alignment_inliers = static_cast<int>(std::count(align.inliers.begin(), align.inliers.end(), true));
  const cv::Matx33d Ra = ToMatx(align.transform.R);
  std::vector<double> pos, rot;
  for (size_t i = 0; i < matched.size(); ++i) {
    SfmEvaluation::Camera c;
    c.name = matched[i]->name;
    c.gt_centre = dst[i];
    c.aligned_centre = align.transform.Apply(src[i]);
    c.position_error_m = Distance(c.aligned_centre, c.gt_centre);
    // World-to-camera rotation of the model in the ground truth's frame: R·Raᵀ.
    const cv::Matx33d r_model = ToMatx(by_name.at(c.name)->pose.R) * Ra.t();
    c.rotation_error_deg = RotationAngleDeg(r_model, ToMatx(matched[i]->pose.R));
    pos.push_back(c.position_error_m);
    rot.push_back(c.rotation_error_deg);
    e.cameras.push_back(c);
  }
  e.position_error_median_m = MedianOrInfinity(pos);
  e.position_error_max_m = *std::max_element(pos.begin(), pos.end());
  e.rotation_error_median_deg = MedianOrInfinity(rot);
  e.rotation_error_max_deg = *std::max_element(rot.begin(), rot.end());
  for (const auto& p : model.points) e.aligned_points.push_back(align.transform.Apply(p.xyz));
  return e;
}

nlohmann::ordered_json ToJson(const SfmEvaluation& e) {
  auto num = [](double v) -> nlohmann::ordered_json {
    if (std::isfinite(v)) return v;
    return nullptr;
  };
  nlohmann::ordered_json j;
  j["images"] = e.images;
  j["registered"] = e.registered;
  j["position_error_median_m"] = num(e.position_error_median_m);
  j["position_error_max_m"] = num(e.position_error_max_m);
  j["rotation_error_median_deg"] = num(e.rotation_error_median_deg);
  j["rotation_error_max_deg"] = num(e.rotation_error_max_deg);
  j["points"] = e.points;
  j["track_length_mean"] = e.track_length_mean;
  j["reprojection_error_mean_px"] = e.reprojection_error_mean_px;
  j["alignment_inliers"] = e.alignment_inliers;
  j["unregistered"] = e.unregistered;
  nlohmann::ordered_json cams = nlohmann::ordered_json::array();
  for (const auto& c : e.cameras) {
    cams.push_back({{"name", c.name},
                    {"position_error_m", c.position_error_m},
                    {"rotation_error_deg", c.rotation_error_deg}});
  }
  j["cameras"] = cams;
  return j;
}

std::string SfmTable(const std::string& label, const SfmEvaluation& e) {
  std::ostringstream s;
  s << std::fixed;
  s << "method        images  registered  pos.err med/max (m)  rot.err med/max (deg)  points  "
       "track  reproj (px)\n";
  s << std::left << std::setw(14) << label << std::right << std::setw(6) << e.images
    << std::setw(12) << e.registered << "  " << std::setprecision(4) << std::setw(8)
    << e.position_error_median_m << " / " << std::setw(7) << e.position_error_max_m << "  "
    << std::setprecision(3) << std::setw(9) << e.rotation_error_median_deg << " / "
    << std::setw(8) << e.rotation_error_max_deg << "  " << std::setw(6) << e.points << "  "
    << std::setprecision(2) << std::setw(5) << e.track_length_mean << "  " << std::setprecision(3)
    << std::setw(11) << e.reprojection_error_mean_px << "\n";
  return s.str();
}

cv::Mat DrawSfmTopView(const SfmEvaluation& e, const std::string& title, int size) {
  cv::Mat img(size, size, CV_8UC3, cv::Scalar(255, 255, 255));
  if (e.gt_centres.size() < 2) return img;
  // The ground truth centres' two main axes (PCA), about their mean.
  cv::Mat data(static_cast<int>(e.gt_centres.size()), 3, CV_64F);
  for (int i = 0; i < data.rows; ++i)
    for (int k = 0; k < 3; ++k) data.at<double>(i, k) = e.gt_centres[i][k];
  cv::PCA pca(data, cv::noArray(), cv::PCA::DATA_AS_ROW, 2);
  auto project = [&](const Vec3& v) {
    cv::Mat row = (cv::Mat_<double>(1, 3) << v[0], v[1], v[2]);
    cv::Mat p = pca.project(row);
    return cv::Point2d(p.at<double>(0), p.at<double>(1));
  };
  std::vector<cv::Point2d> gt, cams, pts;
  for (const auto& c : e.gt_centres) gt.push_back(project(c));
  for (const auto& c : e.cameras) cams.push_back(project(c.aligned_centre));
  for (const auto& p : e.aligned_points) pts.push_back(project(p));
  // Frame: the cameras, and the points' 2nd..98th percentiles.
  std::vector<double> xs, ys;
  for (const auto& p : gt) xs.push_back(p.x), ys.push_back(p.y);
  for (const auto& p : cams) xs.push_back(p.x), ys.push_back(p.y);
  std::vector<double> px, py;
  for (const auto& p : pts) px.push_back(p.x), py.push_back(p.y);
  std::sort(px.begin(), px.end());
  std::sort(py.begin(), py.end());
  if (!px.empty()) {
    xs.push_back(px[px.size() / 50]), xs.push_back(px[px.size() * 49 / 50]);
    ys.push_back(py[py.size() / 50]), ys.push_back(py[py.size() * 49 / 50]);
  }
  const auto [x0, x1] = std::minmax_element(xs.begin(), xs.end());
  const auto [y0, y1] = std::minmax_element(ys.begin(), ys.end());
  const double span = std::max({*x1 - *x0, *y1 - *y0, 1e-9});
  const double margin = 60, scale = (size - 2 * margin) / span;
  const cv::Point2d mid((*x0 + *x1) / 2, (*y0 + *y1) / 2);
  auto to_px = [&](const cv::Point2d& p) {
    return cv::Point(static_cast<int>(size / 2 + (p.x - mid.x) * scale),
                     static_cast<int>(size / 2 - (p.y - mid.y) * scale));
  };
  for (const auto& p : pts) {
    const cv::Point q = to_px(p);
    if (q.x >= 0 && q.y >= 0 && q.x < size && q.y < size) {
      cv::circle(img, q, 1, {120, 120, 120}, cv::FILLED);
    }
  }
  for (size_t i = 0; i < e.cameras.size(); ++i) {
    cv::line(img, to_px(project(e.cameras[i].gt_centre)), to_px(cams[i]), {0, 0, 255}, 1,
             cv::LINE_AA);
  }
  for (const auto& p : gt) cv::circle(img, to_px(p), 7, {0, 160, 0}, 2, cv::LINE_AA);
  for (const auto& p : cams) cv::drawMarker(img, to_px(p), {0, 0, 220}, cv::MARKER_CROSS, 12, 2);
  cv::putText(img, title, {20, 30}, cv::FONT_HERSHEY_SIMPLEX, 0.7, {0, 0, 0}, 2, cv::LINE_AA);
  std::ostringstream s;
  s << std::fixed << std::setprecision(3) << e.registered << "/" << e.images
    << " registered, position error median " << e.position_error_median_m << " m";
  cv::putText(img, s.str(), {20, 58}, cv::FONT_HERSHEY_SIMPLEX, 0.55, {0, 0, 0}, 1, cv::LINE_AA);
  cv::putText(img, "o ground truth   + aligned reconstruction   . points", {20, size - 20},
              cv::FONT_HERSHEY_SIMPLEX, 0.55, {60, 60, 60}, 1, cv::LINE_AA);
  return img;
}

}  // namespace rcm
