#include "rcm/sfm/colmap_model.h"

#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include "rcm/util/check.h"

namespace rcm {

namespace fs = std::filesystem;

double Distance(const Vec3& a, const Vec3& b) {
  return std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                   (a[2] - b[2]) * (a[2] - b[2]));
}

Vec3 CameraPose::Centre() const {
  Vec3 c{};
  for (int i = 0; i < 3; ++i) {
    for (int k = 0; k < 3; ++k) c[i] -= R[k][i] * t[k];
  }
  return c;
}

Mat3 QuaternionToRotation(double w, double x, double y, double z) {
  const double n = std::sqrt(w * w + x * x + y * y + z * z);
  RCM_CHECK(n > 0 && std::isfinite(n), "zero or non-finite quaternion");
  w /= n, x /= n, y /= n, z /= n;
  return {{{1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)},
           {2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)},
           {2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)}}};
}

std::array<double, 4> RotationToQuaternion(const Mat3& R) {
  // Shepperd's method: divide by the largest of the four candidates.
  const double tr = R[0][0] + R[1][1] + R[2][2];
  double w, x, y, z;
  if (tr > 0) {
    const double s = 2 * std::sqrt(1 + tr);
    w = s / 4, x = (R[2][1] - R[1][2]) / s, y = (R[0][2] - R[2][0]) / s, z = (R[1][0] - R[0][1]) / s;
  } else if (R[0][0] > R[1][1] && R[0][0] > R[2][2]) {
    const double s = 2 * std::sqrt(1 + R[0][0] - R[1][1] - R[2][2]);
    w = (R[2][1] - R[1][2]) / s, x = s / 4, y = (R[0][1] + R[1][0]) / s, z = (R[0][2] + R[2][0]) / s;
  } else if (R[1][1] > R[2][2]) {
    const double s = 2 * std::sqrt(1 + R[1][1] - R[0][0] - R[2][2]);
    w = (R[0][2] - R[2][0]) / s, x = (R[0][1] + R[1][0]) / s, y = s / 4, z = (R[1][2] + R[2][1]) / s;
  } else {
    const double s = 2 * std::sqrt(1 + R[2][2] - R[0][0] - R[1][1]);
    w = (R[1][0] - R[0][1]) / s, x = (R[0][2] + R[2][0]) / s, y = (R[1][2] + R[2][1]) / s, z = s / 4;
  }
  const double n = std::sqrt(w * w + x * x + y * y + z * z);
  const double sign = w < 0 ? -1.0 : 1.0;
  return {sign * w / n, sign * x / n, sign * y / n, sign * z / n};
}

namespace {

// Lines of a text file without comments and blank lines, with their numbers.
std::vector<std::pair<int, std::string>> DataLines(const fs::path& path, bool keep_blank = false,
                                                   bool inline_comments = false) {
  std::error_code ec;
  RCM_CHECK(fs::is_regular_file(path, ec), path.string(), " does not exist");
  std::ifstream in(path);
  RCM_CHECK(in.good(), "cannot read ", path.string());
  std::vector<std::pair<int, std::string>> lines;
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (!line.empty() && line[0] == '#') continue;
    if (inline_comments) line = line.substr(0, line.find('#'));
    if (!keep_blank && line.find_first_not_of(" \t") == std::string::npos) continue;
    lines.emplace_back(n, line);
  }
  return lines;
}

std::vector<std::string> Fields(const std::string& line) {
  std::istringstream in(line);
  std::vector<std::string> f;
  for (std::string s; in >> s;) f.push_back(s);
  return f;
}

double Number(const std::string& s, const fs::path& path, int line) {
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  RCM_CHECK(end != s.c_str() && *end == 0 && std::isfinite(v), path.string(), " line ", line,
            ": '", s, "' is not a finite number");
  return v;
}

int64_t Integer(const std::string& s, const fs::path& path, int line) {
  char* end = nullptr;
  const long long v = std::strtoll(s.c_str(), &end, 10);
  RCM_CHECK(end != s.c_str() && *end == 0, path.string(), " line ", line, ": '", s,
            "' is not a whole number");
  return v;
}

CameraPose PoseFrom(const std::vector<std::string>& f, size_t first, const fs::path& path,
                    int line) {
  CameraPose p;
  const double qw = Number(f[first], path, line), qx = Number(f[first + 1], path, line),
               qy = Number(f[first + 2], path, line), qz = Number(f[first + 3], path, line);
  RCM_CHECK(qw != 0 || qx != 0 || qy != 0 || qz != 0, path.string(), " line ", line,
            ": zero quaternion");
  p.R = QuaternionToRotation(qw, qx, qy, qz);
  for (int i = 0; i < 3; ++i) p.t[i] = Number(f[first + 4 + i], path, line);
  return p;
}

}  // namespace

std::vector<GroundTruthCamera> ReadGroundTruthCameras(const fs::path& path) {
  std::vector<GroundTruthCamera> cams;
  std::set<std::string> names;
  for (const auto& [n, line] : DataLines(path)) {
    const auto f = Fields(line);
    RCM_CHECK(f.size() == 14, path.string(), " line ", n, ": ", f.size(),
              " fields, expected 14 (NAME WIDTH HEIGHT FX FY CX CY QW QX QY QZ TX TY TZ)");
    GroundTruthCamera c;
    c.name = f[0];
    c.width = static_cast<int>(Integer(f[1], path, n));
    c.height = static_cast<int>(Integer(f[2], path, n));
    c.fx = Number(f[3], path, n);
    c.fy = Number(f[4], path, n);
    c.cx = Number(f[5], path, n);
    c.cy = Number(f[6], path, n);
    c.pose = PoseFrom(f, 7, path, n);
    RCM_CHECK(names.insert(c.name).second, path.string(), " line ", n, ": camera '", c.name,
              "' listed twice");
    cams.push_back(c);
  }
  RCM_CHECK(!cams.empty(), path.string(), " lists no cameras");
  return cams;
}

ColmapModel ReadColmapTextModel(const fs::path& dir) {
  ColmapModel m;
  const fs::path cameras = dir / "cameras.txt", images = dir / "images.txt",
                 points = dir / "points3D.txt";
  for (const auto& [n, line] : DataLines(cameras)) {
    const auto f = Fields(line);
    RCM_CHECK(f.size() >= 5, cameras.string(), " line ", n, ": too few fields");
    std::vector<double> params;
    for (size_t i = 4; i < f.size(); ++i) params.push_back(Number(f[i], cameras, n));
    const int64_t id = Integer(f[0], cameras, n);
    ColmapModelCamera& camera = m.cameras[id];
    camera.model = f[1];
    camera.width = static_cast<int>(Integer(f[2], cameras, n));
    camera.height = static_cast<int>(Integer(f[3], cameras, n));
    camera.params = params;
    m.camera_params[id] = params;
  }
  // images.txt: two lines per image, the second (the 2-D points) may be empty.
  const auto lines = DataLines(images, /*keep_blank=*/true);
  for (size_t i = 0; i < lines.size();) {
    const auto& [n, line] = lines[i];
    const auto f = Fields(line);
    if (f.empty()) {
      ++i;
      continue;
    }
    RCM_CHECK(f.size() == 10, images.string(), " line ", n, ": ", f.size(),
              " fields, expected 10 (IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME)");
    ColmapImage im;
    im.id = Integer(f[0], images, n);
    im.pose = PoseFrom(f, 1, images, n);
    im.camera_id = Integer(f[8], images, n);
    im.name = f[9];
    if (i + 1 < lines.size()) {
      const auto obs = Fields(lines[i + 1].second);
      RCM_CHECK(obs.size() % 3 == 0, images.string(), " line ", lines[i + 1].first,
                ": the points line needs X Y POINT3D_ID triples");
      const int line2 = lines[i + 1].first;
      for (size_t k = 0; k + 2 < obs.size(); k += 3) {
        ColmapPoint2D p;
        p.x = Number(obs[k], images, line2);
        p.y = Number(obs[k + 1], images, line2);
        p.point3d_id = Integer(obs[k + 2], images, line2);
        im.observations += p.point3d_id != -1;
        im.points2d.push_back(p);
      }
    }
    m.images.push_back(im);
    i += 2;
  }
  for (const auto& [n, line] : DataLines(points)) {
    const auto f = Fields(line);
    RCM_CHECK(f.size() >= 8 && (f.size() - 8) % 2 == 0, points.string(), " line ", n,
              ": expected POINT3D_ID X Y Z R G B ERROR and (IMAGE_ID, POINT2D_IDX) pairs");
    ColmapPoint p;
    p.id = Integer(f[0], points, n);
    for (int k = 0; k < 3; ++k) p.xyz[k] = Number(f[1 + k], points, n);
    p.error = Number(f[7], points, n);
    p.track = static_cast<int64_t>((f.size() - 8) / 2);
    m.points.push_back(p);
  }
  return m;
}

fs::path ColmapModelFolder(const fs::path& dir) {
  std::error_code ec;
  if (!fs::exists(dir / "images.txt", ec) && fs::exists(dir / "sparse" / "images.txt", ec)) {
    return dir / "sparse";
  }
  return dir;
}

fs::path FindColmapTextModel(const fs::path& map) {
  std::error_code ec;
  RCM_CHECK(fs::is_directory(map, ec), "map ", map.string(), " is not a folder");
  const fs::path dir = ColmapModelFolder(map);
  RCM_CHECK(fs::exists(dir / "images.txt", ec), "map ", map.string(),
            " holds no COLMAP text model (cameras.txt, images.txt, points3D.txt, there or in "
            "sparse/): pass an rcm sfm output folder");
  return dir;
}

std::vector<std::pair<int, std::string>> ReadDataLines(const fs::path& path, bool inline_comments) {
  return DataLines(path, /*keep_blank=*/false, inline_comments);
}

std::vector<GroundTruthCamera> ReadKnownCameras(const fs::path& path) {
  std::error_code ec;
  if (!fs::is_directory(path, ec)) return ReadGroundTruthCameras(path);
  const fs::path dir = ColmapModelFolder(path);
  const ColmapModel model = ReadColmapTextModel(dir);
  std::vector<GroundTruthCamera> cams;
  for (const ColmapImage& im : model.images) {
    const auto it = model.cameras.find(im.camera_id);
    RCM_CHECK(it != model.cameras.end(), (dir / "images.txt").string(), ": image ", im.name,
              " names camera ", im.camera_id, ", which cameras.txt lacks");
    const ColmapModelCamera& c = it->second;
    GroundTruthCamera g;
    g.name = im.name;
    g.width = c.width;
    g.height = c.height;
    // Intrinsics as the model has them: a map built on them (rcm sfm
    // --poses) and queries located in it use the same convention.
    if (c.model == "PINHOLE" && c.params.size() == 4) {
      g.fx = c.params[0], g.fy = c.params[1], g.cx = c.params[2], g.cy = c.params[3];
    } else if (c.model == "SIMPLE_PINHOLE" && c.params.size() == 3) {
      g.fx = g.fy = c.params[0], g.cx = c.params[1], g.cy = c.params[2];
    } else {
      RCM_THROW((dir / "cameras.txt").string(), ": image ", im.name, " has a ", c.model,
                " camera; known cameras must be PINHOLE or SIMPLE_PINHOLE (undistort first: "
                "colmap image_undistorter)");
    }
    g.pose = im.pose;
    cams.push_back(g);
  }
  return cams;
}

}  // namespace rcm
