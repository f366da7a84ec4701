#include "rcm/localization/query_list.h"

#include <cmath>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include <opencv2/calib3d.hpp>

#include "rcm/util/check.h"
#include "rcm/util/text_file.h"

namespace rcm {

namespace fs = std::filesystem;

namespace {

// An rcm::Error's message without its "[file.cc:123] " location, for the
// error re-raised with the file and line of the query list.
std::string ErrorMessage(const Error& e) {
  const std::string what = e.what();
  const auto end = what.find("] ");
  return !what.empty() && what[0] == '[' && end != std::string::npos ? what.substr(end + 2) : what;
}

// RCM_CHECK without the condition in the message: these messages are shown to
// users with the file and line of their query list.
template <typename... Args>
void Require(bool ok, const Args&... parts) {
  if (!ok) RCM_THROW(parts...);
}

// Parameter count of each model understood.
const std::map<std::string, size_t>& ModelParams() {
  static const std::map<std::string, size_t> m = {{"SIMPLE_PINHOLE", 3}, {"PINHOLE", 4},
                                                  {"SIMPLE_RADIAL", 4},  {"RADIAL", 5},
                                                  {"OPENCV", 8}};
  return m;
}

double ParseNumber(const std::string& s, const char* what) {
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  Require(end != s.c_str() && *end == 0 && std::isfinite(v), what, " '", s,
            "' is not a finite number");
  return v;
}

int ParseSide(const std::string& s, const char* what) {
  const double v = ParseNumber(s, what);
  Require(v >= 1 && v <= 1e6 && v == std::floor(v), what, " ", s,
            " is not a positive whole number of pixels");
  return static_cast<int>(v);
}

// fx, fy, cx, cy and OpenCV's distortion (k1, k2, p1, p2) of a camera.
void Split(const ColmapModelCamera& c, double* fx, double* fy, double* cx, double* cy,
           double dist[4]) {
  const auto& p = c.params;
  dist[0] = dist[1] = dist[2] = dist[3] = 0;
  if (c.model == "SIMPLE_PINHOLE") {
    *fx = *fy = p[0], *cx = p[1], *cy = p[2];
  } else if (c.model == "PINHOLE") {
    *fx = p[0], *fy = p[1], *cx = p[2], *cy = p[3];
  } else if (c.model == "SIMPLE_RADIAL") {
    *fx = *fy = p[0], *cx = p[1], *cy = p[2], dist[0] = p[3];
  } else if (c.model == "RADIAL") {
    *fx = *fy = p[0], *cx = p[1], *cy = p[2], dist[0] = p[3], dist[1] = p[4];
  } else if (c.model == "OPENCV") {
    *fx = p[0], *fy = p[1], *cx = p[2], *cy = p[3];
    for (int i = 0; i < 4; ++i) dist[i] = p[4 + i];
  } else {
    RCM_THROW("camera model ", c.model, " is not supported");
  }
}

}  // namespace

QueryCamera ParseQueryCamera(const std::string& line) {
  std::istringstream in(line);
  std::vector<std::string> f;
  for (std::string w; in >> w;) f.push_back(w);
  Require(f.size() >= 4, "expected NAME MODEL WIDTH HEIGHT PARAMS..., got ", f.size(),
            " field", f.size() == 1 ? "" : "s");
  QueryCamera q;
  q.name = f[0];
  q.camera.model = f[1];
  const auto it = ModelParams().find(f[1]);
  Require(it != ModelParams().end(), "camera model '", f[1],
            "' is not one of SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV");
  Require(f.size() == 4 + it->second, f[1], " takes ", it->second, " parameters, got ",
            f.size() - 4);
  q.camera.width = ParseSide(f[2], "width");
  q.camera.height = ParseSide(f[3], "height");
  for (size_t i = 4; i < f.size(); ++i) q.camera.params.push_back(ParseNumber(f[i], "parameter"));
  double fx, fy, cx, cy, dist[4];
  Split(q.camera, &fx, &fy, &cx, &cy, dist);
  Require(fx > 0 && fy > 0, "focal length must be positive, got fx ", fx, " fy ", fy);
  Require(cx >= 0 && cx <= q.camera.width && cy >= 0 && cy <= q.camera.height,
            "principal point (", cx, ", ", cy, ") is outside the ", q.camera.width, "x",
            q.camera.height, " image");
  for (double d : dist) {
    Require(std::abs(d) < 10, "distortion ", d, " is not plausible (|k| >= 10)");
  }
  return q;
}

std::vector<QueryCamera> ReadQueryList(const fs::path& path) {
  std::error_code ec;
  RCM_CHECK(fs::is_regular_file(path, ec), "query list ", path.string(), " does not exist");
  std::vector<QueryCamera> queries;
  std::set<std::string> names;
  for (const auto& [number, line] : ReadDataLines(path, /*inline_comments=*/true)) {
    QueryCamera q;
    try {
      q = ParseQueryCamera(line);
    } catch (const Error& e) {
      RCM_THROW("query list ", path.string(), " line ", number, ": ", ErrorMessage(e));
    }
    RCM_CHECK(names.insert(q.name).second, "query list ", path.string(), " line ", number,
              ": query ", q.name, " is listed twice");
    queries.push_back(std::move(q));
  }
  RCM_CHECK(!queries.empty(), "query list ", path.string(), " lists no query");
  return queries;
}

void WriteQueryList(const fs::path& path, const std::vector<QueryCamera>& queries) {
  std::ostringstream out;
  out.precision(17);
  for (const QueryCamera& q : queries) {
    RCM_CHECK(!q.name.empty() && q.name.find_first_of(" \t\r\n") == std::string::npos,
              "query name '", q.name, "' has white space (or is empty): a query list cannot hold it");
    out << q.name << ' ' << q.camera.model << ' ' << q.camera.width << ' ' << q.camera.height;
    for (const double p : q.camera.params) out << ' ' << p;
    out << '\n';
  }
  WriteTextFileAtomically(path, out.str());
}

ColmapModelCamera PinholeCameraFromSpec(const std::string& spec, const cv::Size& size) {
  std::vector<double> v;
  std::stringstream in(spec);
  for (std::string part; std::getline(in, part, ',');) {
    const double x = ParseNumber(part, "--camera value");
    Require(x > 0, "--camera '", spec, "': '", part, "' is not positive");
    v.push_back(x);
  }
  Require(v.size() == 1 || v.size() == 2 || v.size() == 4,
            "--camera takes f, fx,fy or fx,fy,cx,cy, got '", spec, "'");
  ColmapModelCamera c;
  c.model = "PINHOLE";
  c.width = size.width;
  c.height = size.height;
  c.params = {v[0], v.size() >= 2 ? v[1] : v[0], v.size() == 4 ? v[2] : size.width / 2.0,
              v.size() == 4 ? v[3] : size.height / 2.0};
  return c;
}

std::vector<cv::Point2d> UndistortToPinhole(const ColmapModelCamera& camera,
                                            const std::vector<Point2f>& points,
                                            PinholeIntrinsics* intrinsics) {
  double fx, fy, cx, cy, dist[4];
  Split(camera, &fx, &fy, &cx, &cy, dist);
  *intrinsics = {fx, fy, cx, cy};
  std::vector<cv::Point2d> out;
  out.reserve(points.size());
  // COLMAP's parameters count the top-left pixel's centre as (0.5, 0.5).
  for (const Point2f& p : points) out.emplace_back(p.x + 0.5, p.y + 0.5);
  if (dist[0] == 0 && dist[1] == 0 && dist[2] == 0 && dist[3] == 0) return out;
  if (out.empty()) return out;
  const cv::Matx33d K(fx, 0, cx, 0, fy, cy, 0, 0, 1);
  std::vector<cv::Point2d> undistorted;
  cv::undistortPoints(out, undistorted, K, cv::Vec4d(dist[0], dist[1], dist[2], dist[3]),
                      cv::noArray(), K);
  return undistorted;
}

}  // namespace rcm
