#include "rcm/adapt/map_split.h"

#include <algorithm>
#include <cmath>
#include <iterator>
#include <limits>
#include <map>

#include "rcm/reconstruction/reconstruction_pairs.h"
#include "rcm/util/check.h"

namespace rcm {

void MapSplitOptions::Check() const {
  RCM_CHECK(held_share > 0 && held_share < 1, "MapSplitOptions: held_share must be in (0, 1), got ",
            held_share);
  RCM_CHECK(min_held >= 1, "MapSplitOptions: min_held must be >= 1, got ", min_held);
  RCM_CHECK(min_shared_points >= 1, "MapSplitOptions: min_shared_points must be >= 1, got ",
            min_shared_points);
  RCM_CHECK(max_judging_pairs >= 0, "MapSplitOptions: max_judging_pairs must be >= 0, got ",
            max_judging_pairs);
}

namespace {

cv::Matx33d CameraMatrix(const PinholeCamera& c) {
  return {c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1};
}

// Camera 0 to camera 1 for world-to-camera poses: R = R1 R0^T, t = t1 - R t0.
cv::Matx44d RelativePose(const CameraPose& p0, const CameraPose& p1) {
  cv::Matx44d T = cv::Matx44d::eye();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      double v = 0;
      for (int k = 0; k < 3; ++k) v += p1.R[r][k] * p0.R[c][k];
      T(r, c) = v;
    }
  }
  for (int r = 0; r < 3; ++r) {
    double v = p1.t[r];
    for (int k = 0; k < 3; ++k) v -= T(r, k) * p0.t[k];
    T(r, 3) = v;
  }
  return T;
}

}  // namespace

MapSplit SplitMap(const ColmapModel& model, const MapSplitOptions& options) {
  options.Check();
  const int n = static_cast<int>(model.images.size());
  const int held = std::max(options.min_held, static_cast<int>(std::lround(n * options.held_share)));
  RCM_CHECK(n - held >= 2, "a map of ", n, " images is too small to adapt to: ", held,
            " are held aside to judge the result and at least 2 must remain to train on");
  // Images in name order; held-aside ones at the middle of n / held equal runs.
  std::vector<int> order(n);
  for (int i = 0; i < n; ++i) order[i] = i;
  std::sort(order.begin(), order.end(),
            [&](int a, int b) { return model.images[a].name < model.images[b].name; });
  std::vector<bool> is_held(n, false);
  for (int k = 0; k < held; ++k) {
    is_held[order[static_cast<int>(std::floor((k + 0.5) * n / held))]] = true;
  }
  MapSplit split;
  for (int i : order) {
    (is_held[i] ? split.held : split.supervising).push_back(model.images[i].name);
  }
  // Each image's distinct 3-D points, sorted, for the shared counts.
  std::vector<std::vector<int64_t>> points(n);
  for (int i = 0; i < n; ++i) {
    for (const ColmapPoint2D& p : model.images[i].points2d) {
      if (p.point3d_id >= 0) points[i].push_back(p.point3d_id);
    }
    std::sort(points[i].begin(), points[i].end());
    points[i].erase(std::unique(points[i].begin(), points[i].end()), points[i].end());
  }
  const ReconstructionPairOptions camera_checks;
  std::map<int64_t, cv::Matx33d> K;
  auto camera_matrix = [&](int64_t id) {
    auto it = K.find(id);
    if (it != K.end()) return it->second;
    const auto c = model.cameras.find(id);
    RCM_CHECK(c != model.cameras.end(), "the map has no camera ", id);
    return K[id] = CameraMatrix(PinholeFromColmap(id, c->second, camera_checks));
  };
  // Candidates by owner: the pair's first held-aside image in name order.
  struct Candidate {
    PosePair pair;
    int64_t shared = 0;
  };
  std::map<int, std::vector<Candidate>> by_owner;
  for (int a = 0; a < n; ++a) {
    for (int b = a + 1; b < n; ++b) {
      const int i = order[a], j = order[b];
      std::vector<int64_t> shared;
      std::set_intersection(points[i].begin(), points[i].end(), points[j].begin(),
                            points[j].end(), std::back_inserter(shared));
      if (static_cast<int64_t>(shared.size()) < options.min_shared_points) continue;
      const ColmapImage& im0 = model.images[i];
      const ColmapImage& im1 = model.images[j];
      if (!is_held[i] && !is_held[j]) {
        split.covisible.emplace_back(im0.name, im1.name);
        continue;
      }
      PosePair p;
      p.name0 = im0.name;
      p.name1 = im1.name;
      p.K0 = camera_matrix(im0.camera_id);
      p.K1 = camera_matrix(im1.camera_id);
      p.T_0to1 = RelativePose(im0.pose, im1.pose);
      by_owner[is_held[i] ? a : b].push_back({p, static_cast<int64_t>(shared.size())});
    }
  }
  const int quota = std::max(1, options.max_judging_pairs / held);
  for (auto& [owner, candidates] : by_owner) {
    std::stable_sort(candidates.begin(), candidates.end(),
                     [](const Candidate& x, const Candidate& y) { return x.shared > y.shared; });
    const int m = static_cast<int>(candidates.size());
    const int take = options.max_judging_pairs == 0 ? m : std::min(m, quota);
    for (int k = 0; k < take; ++k) {
      split.judging.push_back(candidates[static_cast<int>(std::floor((k + 0.5) * m / take))].pair);
    }
  }
  std::sort(split.judging.begin(), split.judging.end(),
            [](const PosePair& x, const PosePair& y) { return x.Name() < y.Name(); });
  return split;
}

double MapCameraSpacing(const ColmapModel& model) {
  RCM_CHECK(model.images.size() >= 2, "a map of ", model.images.size(),
            " images has no camera spacing");
  std::vector<Vec3> centres;
  for (const ColmapImage& im : model.images) centres.push_back(im.pose.Centre());
  std::vector<double> nearest;
  for (size_t i = 0; i < centres.size(); ++i) {
    double best = std::numeric_limits<double>::infinity();
    for (size_t j = 0; j < centres.size(); ++j) {
      if (j != i) best = std::min(best, Distance(centres[i], centres[j]));
    }
    nearest.push_back(best);
  }
  std::nth_element(nearest.begin(), nearest.begin() + nearest.size() / 2, nearest.end());
  const double spacing = nearest[nearest.size() / 2];
  RCM_CHECK(spacing > 0 && std::isfinite(spacing),
            "the map's cameras have no spacing: most of its camera centres coincide");
  return spacing;
}

}  // namespace rcm
