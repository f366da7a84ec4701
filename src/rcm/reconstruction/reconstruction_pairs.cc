#include "rcm/reconstruction/reconstruction_pairs.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <unordered_map>

#include "rcm/util/check.h"

namespace rcm {

namespace fs = std::filesystem;

ReconstructionDepth ParseReconstructionDepth(const std::string& name) {
  if (name == "sparse") return ReconstructionDepth::kSparse;
  if (name == "dense") return ReconstructionDepth::kDense;
  RCM_THROW("depth mode takes sparse or dense, got '", name, "'");
}

std::string ReconstructionDepthName(ReconstructionDepth depth) {
  return depth == ReconstructionDepth::kSparse ? "sparse" : "dense";
}

void ReconstructionPairOptions::Check() const {
  RCM_CHECK(min_overlap >= 0 && min_overlap <= max_overlap && max_overlap <= 1,
            "overlap range must satisfy 0 <= min_overlap <= max_overlap <= 1, got [", min_overlap,
            ", ", max_overlap, "]");
  RCM_CHECK(min_shared_points >= 1, "min_shared_points must be >= 1, got ", min_shared_points);
  RCM_CHECK(max_pairs_per_image >= 1, "max_pairs_per_image must be >= 1, got ",
            max_pairs_per_image);
  RCM_CHECK(max_side >= 0, "max_side must be >= 0, got ", max_side);
  RCM_CHECK(splat_radius >= 0, "splat_radius must be >= 0, got ", splat_radius);
  RCM_CHECK(max_triangle_edge > 0, "max_triangle_edge must be > 0, got ", max_triangle_edge);
  RCM_CHECK(max_depth_ratio >= 1, "max_depth_ratio must be >= 1, got ", max_depth_ratio);
  RCM_CHECK(max_reprojection_error > 0, "max_reprojection_error must be > 0, got ",
            max_reprojection_error);
  RCM_CHECK(max_distortion >= 0, "max_distortion must be >= 0, got ", max_distortion);
}

PinholeCamera PinholeFromColmap(int64_t camera_id, const ColmapModelCamera& camera,
                                const ReconstructionPairOptions& options) {
  const auto& p = camera.params;
  // Parameter counts and where the distortion coefficients start.
  static const std::map<std::string, std::pair<size_t, size_t>> kModels = {
      {"SIMPLE_PINHOLE", {3, 3}},
      {"PINHOLE", {4, 4}},
      {"SIMPLE_RADIAL", {4, 3}},
      {"RADIAL", {5, 3}},
      {"OPENCV", {8, 4}}};
  const auto it = kModels.find(camera.model);
  RCM_CHECK(it != kModels.end(), "camera ", camera_id, ": model ", camera.model,
            " is not supported (PINHOLE, SIMPLE_PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV)");
  RCM_CHECK(p.size() == it->second.first, "camera ", camera_id, " (", camera.model, ") has ",
            p.size(), " parameters, expected ", it->second.first);
  RCM_CHECK(camera.width > 0 && camera.height > 0, "camera ", camera_id, " has size ", camera.width,
            "x", camera.height);
  for (size_t i = it->second.second; i < p.size(); ++i) {
    RCM_CHECK(options.allow_distortion || std::abs(p[i]) <= options.max_distortion, "camera ",
              camera_id, " (", camera.model, ") has distortion coefficient ", p[i],
              " above the bound ", options.max_distortion,
              "; distortion is ignored, so allow it explicitly (--allow-distortion) or "
              "undistort the images first (colmap image_undistorter)");
  }
  PinholeCamera c;
  c.width = camera.width;
  c.height = camera.height;
  const bool one_focal = camera.model == "SIMPLE_PINHOLE" || camera.model == "SIMPLE_RADIAL" ||
                         camera.model == "RADIAL";
  c.fx = p[0];
  c.fy = one_focal ? p[0] : p[1];
  c.cx = (one_focal ? p[1] : p[2]) - 0.5;  // COLMAP's pixel centres at +0.5
  c.cy = (one_focal ? p[2] : p[3]) - 0.5;
  RCM_CHECK(c.fx > 0 && c.fy > 0, "camera ", camera_id, " has non-positive focal length");
  return c;
}

std::vector<ReconstructionPair> SelectReconstructionPairs(
    const std::vector<std::vector<int64_t>>& image_points,
    const ReconstructionPairOptions& options) {
  options.Check();
  const int64_t n = static_cast<int64_t>(image_points.size());
  std::vector<std::vector<int64_t>> sorted(image_points);
  for (auto& v : sorted) {
    std::sort(v.begin(), v.end());
    v.erase(std::unique(v.begin(), v.end()), v.end());
  }
  std::vector<ReconstructionPair> candidates;
  for (int64_t i = 0; i < n; ++i) {
    for (int64_t j = i + 1; j < n; ++j) {
      if (sorted[i].empty() || sorted[j].empty()) continue;
      int64_t shared = 0;
      for (size_t a = 0, b = 0; a < sorted[i].size() && b < sorted[j].size();) {
        if (sorted[i][a] < sorted[j][b]) {
          ++a;
        } else if (sorted[i][a] > sorted[j][b]) {
          ++b;
        } else {
          ++shared, ++a, ++b;
        }
      }
      if (shared < options.min_shared_points) continue;
      const double overlap = static_cast<double>(shared) /
                             static_cast<double>(std::min(sorted[i].size(), sorted[j].size()));
      if (overlap < options.min_overlap || overlap > options.max_overlap) continue;
      candidates.push_back({i, j, shared, overlap});
    }
  }
  // Bins over the overlap range, each sorted by shared points (most first),
  // then taken round-robin: the k-th pair of every bin before the (k+1)-th.
  const int bins = std::max(options.max_pairs_per_image, 1);
  std::vector<std::vector<ReconstructionPair>> binned(bins);
  const double width = std::max(options.max_overlap - options.min_overlap, 1e-12);
  for (const auto& c : candidates) {
    const int b =
        std::clamp(static_cast<int>((c.overlap - options.min_overlap) / width * bins), 0, bins - 1);
    binned[b].push_back(c);
  }
  for (auto& v : binned) {
    std::stable_sort(v.begin(), v.end(), [](const auto& a, const auto& b) {
      return a.shared != b.shared ? a.shared > b.shared
                                  : std::tie(a.image0, a.image1) < std::tie(b.image0, b.image1);
    });
  }
  std::vector<int> count(n, 0);
  std::vector<ReconstructionPair> kept;
  for (size_t k = 0;; ++k) {
    bool any = false;
    for (const auto& v : binned) {
      if (k >= v.size()) continue;
      any = true;
      const auto& c = v[k];
      if (count[c.image0] < options.max_pairs_per_image &&
          count[c.image1] < options.max_pairs_per_image) {
        ++count[c.image0], ++count[c.image1];
        kept.push_back(c);
      }
    }
    if (!any) break;
  }
  std::sort(kept.begin(), kept.end(), [](const auto& a, const auto& b) {
    return std::tie(a.image0, a.image1) < std::tie(b.image0, b.image1);
  });
  return kept;
}

namespace {

void SplatSparse(const std::vector<ProjectedPoint>& points, int width, int height, int radius,
                 float* d) {
  for (const auto& p : points) {
    const int x0 = static_cast<int>(std::lround(p.x)), y0 = static_cast<int>(std::lround(p.y));
    for (int y = y0 - radius; y <= y0 + radius; ++y) {
      for (int x = x0 - radius; x <= x0 + radius; ++x) {
        if (x < 0 || y < 0 || x >= width || y >= height) continue;
        if ((x - p.x) * (x - p.x) + (y - p.y) * (y - p.y) > (radius + 0.5) * (radius + 0.5)) {
          continue;
        }
        float& v = d[static_cast<int64_t>(y) * width + x];
        if (v == 0 || p.depth < v) v = static_cast<float>(p.depth);  // nearest to the camera wins
      }
    }
  }
}

void FillDense(const std::vector<ProjectedPoint>& points, int width, int height,
               const ReconstructionPairOptions& o, float* d) {
  // Subdiv2D keeps float vertices; the depth of each inserted vertex by id
  // (duplicates map to the first vertex: keep the nearer depth).
  cv::Subdiv2D subdiv(cv::Rect(-1, -1, width + 2, height + 2));
  std::map<int, double> depth_of;
  for (const auto& p : points) {
    if (p.x < -0.5 || p.y < -0.5 || p.x > width - 0.5 || p.y > height - 0.5) continue;
    const int id = subdiv.insert(cv::Point2f(static_cast<float>(p.x), static_cast<float>(p.y)));
    auto [it, inserted] = depth_of.emplace(id, p.depth);
    if (!inserted) it->second = std::min(it->second, p.depth);
  }
  if (depth_of.size() < 3) return;
  std::vector<cv::Vec6f> list;
  subdiv.getTriangleList(list);
  // Vertex ids of the listed triangles by their coordinates (exact floats).
  std::map<std::pair<float, float>, int> id_of;
  for (const auto& [id, depth] : depth_of) {
    const cv::Point2f v = subdiv.getVertex(id);
    id_of.emplace(std::make_pair(v.x, v.y), id);
  }
  const double max_edge2 = o.max_triangle_edge * o.max_triangle_edge;
  for (const auto& t : list) {
    double xs[3], ys[3], inv[3];
    bool ok = true;
    double zmin = 0, zmax = 0;
    for (int k = 0; k < 3 && ok; ++k) {
      const auto it = id_of.find({t[2 * k], t[2 * k + 1]});
      if (it == id_of.end()) {
        ok = false;  // one of Subdiv2D's outer vertices
        break;
      }
      xs[k] = t[2 * k];
      ys[k] = t[2 * k + 1];
      const double z = depth_of[it->second];
      inv[k] = 1.0 / z;
      zmin = k == 0 ? z : std::min(zmin, z);
      zmax = k == 0 ? z : std::max(zmax, z);
    }
    if (!ok || zmax > o.max_depth_ratio * zmin) continue;
    bool small = true;
    for (int k = 0; k < 3; ++k) {
      const int l = (k + 1) % 3;
      const double dx = xs[k] - xs[l], dy = ys[k] - ys[l];
      if (dx * dx + dy * dy > max_edge2) small = false;
    }
    if (!small) continue;
    const double den = (ys[1] - ys[2]) * (xs[0] - xs[2]) + (xs[2] - xs[1]) * (ys[0] - ys[2]);
    if (std::abs(den) < 1e-12) continue;
    const int x_lo = std::max(0, static_cast<int>(std::ceil(std::min({xs[0], xs[1], xs[2]}))));
    const int x_hi =
        std::min(width - 1, static_cast<int>(std::floor(std::max({xs[0], xs[1], xs[2]}))));
    const int y_lo = std::max(0, static_cast<int>(std::ceil(std::min({ys[0], ys[1], ys[2]}))));
    const int y_hi =
        std::min(height - 1, static_cast<int>(std::floor(std::max({ys[0], ys[1], ys[2]}))));
    constexpr double kEps = -1e-9;
    for (int y = y_lo; y <= y_hi; ++y) {
      for (int x = x_lo; x <= x_hi; ++x) {
        const double a = ((ys[1] - ys[2]) * (x - xs[2]) + (xs[2] - xs[1]) * (y - ys[2])) / den;
        const double b = ((ys[2] - ys[0]) * (x - xs[2]) + (xs[0] - xs[2]) * (y - ys[2])) / den;
        const double c = 1 - a - b;
        if (a < kEps || b < kEps || c < kEps) continue;
        // Inverse depth is affine in the image for a plane: interpolate it.
        const float z = static_cast<float>(1.0 / (a * inv[0] + b * inv[1] + c * inv[2]));
        float& v = d[static_cast<int64_t>(y) * width + x];
        if (v == 0 || z < v) v = z;
      }
    }
  }
}

torch::Tensor Matrix(const Mat3& R, const Vec3& t) {
  auto T = torch::eye(4, torch::kDouble);
  auto a = T.accessor<double, 2>();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) a[r][c] = R[r][c];
    a[r][3] = t[r];
  }
  return T;
}

}  // namespace

torch::Tensor DepthFromPoints(const std::vector<ProjectedPoint>& points, int width, int height,
                              const ReconstructionPairOptions& options) {
  options.Check();
  RCM_CHECK(width > 0 && height > 0, "depth map of size ", width, "x", height);
  std::vector<ProjectedPoint> valid;
  for (const auto& p : points) {
    if (p.depth > 0 && std::isfinite(p.depth) && std::isfinite(p.x) && std::isfinite(p.y)) {
      valid.push_back(p);
    }
  }
  auto depth = torch::zeros({height, width}, torch::kFloat);
  float* d = depth.data_ptr<float>();
  if (options.depth == ReconstructionDepth::kSparse) {
    SplatSparse(valid, width, height, options.splat_radius, d);
  } else {
    FillDense(valid, width, height, options, d);
  }
  return depth;
}

ReconstructionPairsResult PairsFromReconstruction(const fs::path& model_dir,
                                                  const fs::path& images_dir,
                                                  const ReconstructionPairOptions& options) {
  options.Check();
  std::error_code ec;
  RCM_CHECK(fs::is_directory(model_dir, ec), "model folder ", model_dir.string(),
            " does not exist");
  for (const char* f : {"cameras.txt", "images.txt", "points3D.txt"}) {
    RCM_CHECK(fs::is_regular_file(model_dir / f, ec), "model folder ", model_dir.string(),
              " has no ", f,
              " (a COLMAP text model; convert a binary one with colmap model_converter "
              "--output_type TXT)");
  }
  RCM_CHECK(fs::is_directory(images_dir, ec), "images folder ", images_dir.string(),
            " does not exist");
  const ColmapModel model = ReadColmapTextModel(model_dir);
  RCM_CHECK(!model.images.empty(), model_dir.string(), "/images.txt lists no images");
  std::unordered_map<int64_t, Vec3> xyz;
  for (const auto& p : model.points) xyz[p.id] = p.xyz;
  std::map<int64_t, PinholeCamera> cameras;
  for (const auto& [id, c] : model.cameras) cameras[id] = PinholeFromColmap(id, c, options);

  ReconstructionPairsResult result;
  result.images = static_cast<int64_t>(model.images.size());
  std::vector<std::vector<int64_t>> image_points(model.images.size());
  for (size_t i = 0; i < model.images.size(); ++i) {
    const auto& im = model.images[i];
    RCM_CHECK(cameras.count(im.camera_id), model_dir.string(), "/images.txt: image ", im.name,
              " uses camera ", im.camera_id, ", which cameras.txt does not list");
    for (const auto& p : im.points2d) {
      if (p.point3d_id == -1) continue;
      RCM_CHECK(xyz.count(p.point3d_id), model_dir.string(), "/images.txt: image ", im.name,
                " observes 3-D point ", p.point3d_id, ", which points3D.txt does not list");
      image_points[i].push_back(p.point3d_id);
    }
  }
  result.pairs = SelectReconstructionPairs(image_points, options);
  RCM_CHECK(!result.pairs.empty(), "no image pair of ", model_dir.string(), " has an overlap in [",
            options.min_overlap, ", ", options.max_overlap, "] with at least ",
            options.min_shared_points, " shared points (", model.images.size(), " images)");

  // Each used image once: grey image, depth and K at max_side.
  std::map<int64_t, ResizedView> views;
  double valid_sum = 0;
  for (const auto& pair : result.pairs) {
    for (const int64_t i : {pair.image0, pair.image1}) {
      if (views.count(i)) continue;
      const auto& im = model.images[i];
      const PinholeCamera& cam = cameras.at(im.camera_id);
      const fs::path file = images_dir / im.name;
      RCM_CHECK(fs::is_regular_file(file, ec), "image ", im.name, " of the model is missing from ",
                images_dir.string());
      const cv::Mat grey = cv::imread(file.string(), cv::IMREAD_GRAYSCALE);
      RCM_CHECK(!grey.empty(), "cannot read image ", file.string());
      RCM_CHECK(grey.cols == cam.width && grey.rows == cam.height, "image ", file.string(), " is ",
                grey.cols, "x", grey.rows, " but its camera ", im.camera_id, " is ", cam.width, "x",
                cam.height);
      std::vector<ProjectedPoint> projected;
      const double max_err2 = options.max_reprojection_error * options.max_reprojection_error;
      for (const auto& p : im.points2d) {
        if (p.point3d_id == -1) continue;
        const Vec3& X = xyz.at(p.point3d_id);
        Vec3 c{};
        for (int r = 0; r < 3; ++r) {
          c[r] = im.pose.R[r][0] * X[0] + im.pose.R[r][1] * X[1] + im.pose.R[r][2] * X[2] +
                 im.pose.t[r];
        }
        if (c[2] <= 0) continue;
        const double u = cam.fx * c[0] / c[2] + cam.cx, v = cam.fy * c[1] / c[2] + cam.cy;
        const double du = u - (p.x - 0.5), dv = v - (p.y - 0.5);  // keypoint in rcm pixels
        if (du * du + dv * dv > max_err2) continue;
        projected.push_back({u, v, c[2]});
      }
      const torch::Tensor depth = DepthFromPoints(projected, cam.width, cam.height, options);
      auto K = torch::zeros({3, 3}, torch::kDouble);
      auto k = K.accessor<double, 2>();
      k[0][0] = cam.fx, k[1][1] = cam.fy, k[0][2] = cam.cx, k[1][2] = cam.cy, k[2][2] = 1;
      const torch::Tensor image =
          torch::from_blob(const_cast<uint8_t*>(grey.ptr<uint8_t>()), {grey.rows, grey.cols},
                           {static_cast<int64_t>(grey.step[0]), 1}, torch::kUInt8)
              .clone();
      const ImageSize from{grey.rows, grey.cols};
      const ImageSize to = options.max_side > 0 ? FitSize(from, options.max_side, 1) : from;
      ResizedView view = ResizeView(image, depth, K, to);
      valid_sum += (view.depth > 0).to(torch::kDouble).mean().item<double>();
      views.emplace(i, std::move(view));
    }
  }
  result.images_used = static_cast<int64_t>(views.size());
  result.mean_valid_depth = valid_sum / std::max<double>(1, static_cast<double>(views.size()));
  for (const auto& pair : result.pairs) {
    const auto& a = model.images[pair.image0];
    const auto& b = model.images[pair.image1];
    const auto& va = views.at(pair.image0);
    const auto& vb = views.at(pair.image1);
    DepthPairRecord r;
    r.name = a.name + " " + b.name;
    r.image0 = va.image;
    r.image1 = vb.image;
    r.depth0 = va.depth;
    r.depth1 = vb.depth;
    r.K0 = va.K;
    r.K1 = vb.K;
    r.T_0to1 =
        torch::matmul(Matrix(b.pose.R, b.pose.t), torch::inverse(Matrix(a.pose.R, a.pose.t)));
    r.files = {(images_dir / a.name).string(), (images_dir / b.name).string()};
    r.Check();
    result.set.pairs.push_back(std::move(r));
  }
  result.set.source = model_dir.string();
  return result;
}

}  // namespace rcm
