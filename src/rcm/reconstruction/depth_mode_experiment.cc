// The depth-mode experiment of docs/training_data.md ("Pairs from a
// reconstruction"): for every pair of a depth pack, 1000 corners of image 0
// (cv::goodFeaturesToTrack, a stand-in for MagicPoint) are warped with
// WarpByDepth; reports the share with a valid warp, their Sampson error under
// independent ground-truth cameras (a cameras file in the format of
// ../shared/data/multiview/buddha/cameras.txt, scaled to the pack's size), the
// offset of the best normalised cross-correlation match of a 15x15 patch within
// 12 px of the warped point (scores above 0.8: depth error along the epipolar
// line), and what the depth consistency check rejects: target depth nearer
// (occluded) or farther than the warped depth.
//   rcm_depth_mode_experiment PACK [GT_CAMERAS]
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <vector>

#include "rcm/sfm/colmap_model.h"
#include "rcm/train/depth_pairs.h"
#include "rcm/train/supervision.h"

using namespace rcm;

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s PACK [GT_CAMERAS]\n", argv[0]);
    return 2;
  }
  const DepthPairSet set = ReadDepthPack(argv[1]);
  std::map<std::string, GroundTruthCamera> gt;
  if (argc > 2) {
    for (const auto& c : ReadGroundTruthCameras(argv[2])) gt[c.name] = c;
  }
  int64_t corners = 0, valid = 0, depth0 = 0, inside = 0, nearer = 0, farther = 0, no_depth1 = 0;
  std::vector<double> sampson, ncc_offset;
  for (const auto& p : set.pairs) {
    cv::Mat im0(p.image0.size(0), p.image0.size(1), CV_8U, p.image0.data_ptr<uint8_t>());
    cv::Mat im1(p.image1.size(0), p.image1.size(1), CV_8U, p.image1.data_ptr<uint8_t>());
    std::vector<cv::Point2f> pts;
    cv::goodFeaturesToTrack(im0, pts, 1000, 0.001, 4);
    if (pts.empty()) continue;
    auto xy = torch::zeros({static_cast<int64_t>(pts.size()), 2});
    for (size_t i = 0; i < pts.size(); ++i) xy[i][0] = pts[i].x, xy[i][1] = pts[i].y;
    const Warp w = WarpByDepth(xy, p.depth0, p.depth1, p.K0, p.K1, p.T_0to1);
    DepthWarpOptions loose;
    loose.max_relative_depth_error = 1e9;
    const Warp all = WarpByDepth(xy, p.depth0, p.depth1, p.K0, p.K1, p.T_0to1, loose);
    // The warped depth z, to classify rejections.
    auto K0 = p.K0.accessor<double, 2>();
    auto T = p.T_0to1.accessor<double, 2>();
    auto d0 = p.depth0.accessor<float, 2>();
    auto d1 = p.depth1.accessor<float, 2>();
    corners += static_cast<int64_t>(pts.size());
    // Ground-truth fundamental matrix (frame-independent), at the pack's size.
    bool has_gt = false;
    cv::Matx33d F;
    std::istringstream names(p.name);
    std::string n0, n1;
    names >> n0 >> n1;
    n0 = std::filesystem::path(n0).filename().string();  // rcm sfm names may be paths
    n1 = std::filesystem::path(n1).filename().string();
    if (!gt.empty() && (!gt.count(n0) || !gt.count(n1)) && &p == &set.pairs[0]) {
      std::fprintf(stderr, "no GT camera for '%s' or '%s'\n", n0.c_str(), n1.c_str());
    }
    if (gt.count(n0) && gt.count(n1)) {
      has_gt = true;
      auto K = [&](const GroundTruthCamera& c, int64_t w_, int64_t h_) {
        const double sx = static_cast<double>(w_) / c.width,
                     sy = static_cast<double>(h_) / c.height;
        return cv::Matx33d(c.fx * sx, 0, (c.cx + 0.5) * sx - 0.5, 0, c.fy * sy,
                           (c.cy + 0.5) * sy - 0.5, 0, 0, 1);
      };
      const auto& a = gt[n0];
      const auto& b = gt[n1];
      cv::Matx33d Ra, Rb;
      cv::Vec3d ta, tb;
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) Ra(r, c) = a.pose.R[r][c], Rb(r, c) = b.pose.R[r][c];
        ta[r] = a.pose.t[r], tb[r] = b.pose.t[r];
      }
      const cv::Matx33d R = Rb * Ra.t();
      const cv::Vec3d t = tb - R * ta;
      const cv::Matx33d tx(0, -t[2], t[1], t[2], 0, -t[0], -t[1], t[0], 0);
      F = K(b, im1.cols, im1.rows).inv().t() * tx * R * K(a, im0.cols, im0.rows).inv();
    }
    for (size_t i = 0; i < pts.size(); ++i) {
      const int x = static_cast<int>(std::lround(pts[i].x)),
                y = static_cast<int>(std::lround(pts[i].y));
      const float z0 = d0[y][x];
      if (z0 <= 0) continue;
      ++depth0;
      const double X = (pts[i].x - K0[0][2]) / K0[0][0] * z0,
                   Y = (pts[i].y - K0[1][2]) / K0[1][1] * z0;
      const double z = T[2][0] * X + T[2][1] * Y + T[2][2] * z0 + T[2][3];
      if (all.valid[i].item<bool>()) {
        ++inside;
        const float u = all.points[i][0].item<float>(), v = all.points[i][1].item<float>();
        const float zt = d1[static_cast<int>(v)][static_cast<int>(u)];
        if (!w.valid[i].item<bool>()) {
          if (zt <= 0) {
            ++no_depth1;
          } else if (zt < z) {
            ++nearer;
          } else {
            ++farther;
          }
        }
      }
      if (!w.valid[i].item<bool>()) continue;
      ++valid;
      const double u = w.points[i][0].item<float>(), v = w.points[i][1].item<float>();
      if (has_gt) {
        const cv::Vec3d a(pts[i].x, pts[i].y, 1), b(u, v, 1);
        const cv::Vec3d Fa = F * a, Ftb = F.t() * b;
        const double e = b.dot(Fa);
        sampson.push_back(std::abs(e) / std::sqrt(Fa[0] * Fa[0] + Fa[1] * Fa[1] + Ftb[0] * Ftb[0] +
                                                  Ftb[1] * Ftb[1]));
      }
      constexpr int kHalf = 7, kSearch = 12;
      const cv::Rect patch(x - kHalf, y - kHalf, 2 * kHalf + 1, 2 * kHalf + 1);
      const int ux = static_cast<int>(std::lround(u)), vy = static_cast<int>(std::lround(v));
      const cv::Rect area(ux - kHalf - kSearch, vy - kHalf - kSearch, 2 * (kHalf + kSearch) + 1,
                          2 * (kHalf + kSearch) + 1);
      if ((patch & cv::Rect(0, 0, im0.cols, im0.rows)) != patch ||
          (area & cv::Rect(0, 0, im1.cols, im1.rows)) != area) {
        continue;
      }
      cv::Mat score;
      cv::matchTemplate(im1(area), im0(patch), score, cv::TM_CCOEFF_NORMED);
      double best;
      cv::Point at;
      cv::minMaxLoc(score, nullptr, &best, nullptr, &at);
      if (best < 0.8) continue;
      const double dx = area.x + at.x + kHalf - u, dy = area.y + at.y + kHalf - v;
      ncc_offset.push_back(std::hypot(dx, dy));
    }
  }
  auto median = [](std::vector<double> v) -> double {
    if (v.empty()) return NAN;
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  auto share_below = [](const std::vector<double>& v, double t) -> double {
    return v.empty() ? NAN : std::count_if(v.begin(), v.end(), [t](double x) {
                               return x < t;
                             }) / static_cast<double>(v.size());
  };
  std::printf("pairs %lld corners %lld: depth at corner %.1f%%, valid warp %.1f%%\n",
              static_cast<long long>(set.size()), static_cast<long long>(corners),
              100.0 * depth0 / corners, 100.0 * valid / corners);
  std::printf(
      "rejected by the consistency check (of %lld inside): no target depth %lld, target "
      "nearer (occluded) %lld, target farther %lld\n",
      static_cast<long long>(inside), static_cast<long long>(no_depth1),
      static_cast<long long>(nearer), static_cast<long long>(farther));
  std::printf("Sampson error under GT cameras: median %.2f px, <1 px %.1f%%, <3 px %.1f%% (%zu)\n",
              median(sampson), 100 * share_below(sampson, 1), 100 * share_below(sampson, 3),
              sampson.size());
  std::printf(
      "NCC offset (score > 0.8): median %.2f px, <1 px %.1f%%, <3 px %.1f%% (%zu of %lld)\n",
      median(ncc_offset), 100 * share_below(ncc_offset, 1), 100 * share_below(ncc_offset, 3),
      ncc_offset.size(), static_cast<long long>(valid));
  return 0;
}
