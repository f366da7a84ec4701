#include "rcm/localization/localization_map.h"

#include <algorithm>
#include <cmath>
#include <map>

#include "rcm/sfm/sfm_shards.h"
#include "rcm/util/check.h"

namespace rcm {

namespace fs = std::filesystem;

namespace {

void BuildIndex(LocalizationMapImage& im, float cell) {
  im.cell = cell;
  float w = 1, h = 1;
  for (const Point2f& p : im.keypoints) w = std::max(w, p.x + 1), h = std::max(h, p.y + 1);
  im.cols = static_cast<int>(std::ceil(w / cell)) + 1;
  im.rows = static_cast<int>(std::ceil(h / cell)) + 1;
  std::vector<int> count(static_cast<size_t>(im.cols) * im.rows + 1, 0);
  auto cell_of = [&](const Point2f& p) {
    const int c = std::clamp(static_cast<int>(std::floor(p.x / cell)), 0, im.cols - 1);
    const int r = std::clamp(static_cast<int>(std::floor(p.y / cell)), 0, im.rows - 1);
    return r * im.cols + c;
  };
  for (const Point2f& p : im.keypoints) ++count[cell_of(p) + 1];
  for (size_t i = 1; i < count.size(); ++i) count[i] += count[i - 1];
  im.cell_start = count;
  im.order.assign(im.keypoints.size(), 0);
  std::vector<int> fill(count.begin(), count.end() - 1);
  for (int i = 0; i < static_cast<int>(im.keypoints.size()); ++i) {
    im.order[fill[cell_of(im.keypoints[i])]++] = i;
  }
}

}  // namespace

LocalizationMap LoadLocalizationMap(const fs::path& map, const fs::path& images,
                                    double snap_radius) {
  RCM_CHECK(snap_radius > 0 && std::isfinite(snap_radius), "snap radius must be > 0, got ",
            snap_radius);
  std::error_code ec;
  const fs::path dir = FindColmapTextModel(map);
  RCM_CHECK(fs::is_directory(images, ec), "map image folder ", images.string(),
            " does not exist");
  const ColmapModel model = ReadColmapTextModel(dir);
  LocalizationMap m;
  m.model_dir = dir;
  m.points = static_cast<int64_t>(model.points.size());
  m.poses_given = dir != map && fs::exists(map / kSfmKnownPosesDir / "images.txt", ec);
  RCM_CHECK(m.points > 0, "map ", dir.string(), " has no 3-D points (points3D.txt is empty)");
  std::map<int64_t, const ColmapPoint*> points;
  for (const auto& p : model.points) points[p.id] = &p;
  for (const ColmapImage& image : model.images) {
    LocalizationMapImage im;
    im.name = image.name;
    im.path = (images / image.name).string();
    im.pose = image.pose;
    im.camera = model.cameras.at(image.camera_id);  // ReadColmapTextModel checked it is there
    RCM_CHECK(fs::is_regular_file(im.path, ec), "map image ", image.name, " (in ",
              (dir / "images.txt").string(), ") is not in ", images.string());
    for (const ColmapPoint2D& k : image.points2d) {
      if (k.point3d_id < 0) continue;
      const auto it = points.find(k.point3d_id);
      if (it == points.end()) continue;  // a dangling id: COLMAP filtered the point
      im.keypoints.push_back({static_cast<float>(k.x - 0.5), static_cast<float>(k.y - 0.5)});
      im.points.push_back(it->second->xyz);
    }
    BuildIndex(im, static_cast<float>(std::max(snap_radius, 1.0)));
    m.images.push_back(std::move(im));
  }
  RCM_CHECK(!m.images.empty(), "map ", dir.string(), " has no registered images");
  return m;
}

int NearestPoint(const LocalizationMapImage& im, const Point2f& p, double radius) {
  if (im.keypoints.empty() || !std::isfinite(p.x) || !std::isfinite(p.y)) return -1;
  const int c0 = static_cast<int>(std::floor((p.x - radius) / im.cell));
  const int c1 = static_cast<int>(std::floor((p.x + radius) / im.cell));
  const int r0 = static_cast<int>(std::floor((p.y - radius) / im.cell));
  const int r1 = static_cast<int>(std::floor((p.y + radius) / im.cell));
  int best = -1;
  double best_d2 = radius * radius;
  for (int r = std::max(r0, 0); r <= std::min(r1, im.rows - 1); ++r) {
    for (int c = std::max(c0, 0); c <= std::min(c1, im.cols - 1); ++c) {
      const int cell = r * im.cols + c;
      for (int k = im.cell_start[cell]; k < im.cell_start[cell + 1]; ++k) {
        const int i = im.order[k];
        const double dx = im.keypoints[i].x - p.x, dy = im.keypoints[i].y - p.y;
        const double d2 = dx * dx + dy * dy;
        if (d2 <= best_d2) best_d2 = d2, best = i;
      }
    }
  }
  return best;
}

void RemoveMapImages(LocalizationMap& map, const std::vector<std::string>& names) {
  for (const std::string& name : names) {
    const auto it = std::find_if(map.images.begin(), map.images.end(),
                                 [&](const LocalizationMapImage& im) { return im.name == name; });
    RCM_CHECK(it != map.images.end(), "map image ", name, " left out is not in the map ",
              map.model_dir.string());
    map.images.erase(it);
  }
  RCM_CHECK(!map.images.empty(), "leaving out ", names.size(), " images leaves no image in the map ",
            map.model_dir.string());
}

std::filesystem::path AdaptedWeightsPath(const std::filesystem::path& map,
                                         const std::string& method) {
  return map / ("adapted_" + method + ".safetensors");
}

}  // namespace rcm
