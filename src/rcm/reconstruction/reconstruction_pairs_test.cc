#include "rcm/reconstruction/reconstruction_pairs.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "rcm/util/check.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

// Images that each see a run of point ids [first, first + count).
std::vector<int64_t> Ids(int64_t first, int64_t count) {
  std::vector<int64_t> v(count);
  for (int64_t i = 0; i < count; ++i) v[i] = first + i;
  return v;
}

TEST(SelectReconstructionPairs, KeepsTheOverlapRange) {
  // Overlaps with image 0 (100 points): 0.9, 0.5, 0.2, 0.05.
  const std::vector<std::vector<int64_t>> points = {Ids(0, 100), Ids(10, 100), Ids(50, 100),
                                                    Ids(80, 100), Ids(95, 100)};
  ReconstructionPairOptions o;
  const auto pairs = SelectReconstructionPairs(points, o);
  std::set<std::pair<int64_t, int64_t>> kept;
  for (const auto& p : pairs) {
    kept.insert({p.image0, p.image1});
    EXPECT_GE(p.overlap, o.min_overlap);
    EXPECT_LE(p.overlap, o.max_overlap);
    EXPECT_EQ(p.overlap, static_cast<double>(p.shared) / 100);
  }
  EXPECT_FALSE(kept.count({0, 1}));  // 0.9: too close
  EXPECT_TRUE(kept.count({0, 2}));   // 0.5
  EXPECT_TRUE(kept.count({0, 3}));   // 0.2
  EXPECT_FALSE(kept.count({0, 4}));  // 0.05: too little
  // Overlap is shared / the smaller image's point count.
  const auto small = SelectReconstructionPairs({Ids(0, 100), Ids(0, 40)}, o);
  EXPECT_TRUE(small.empty());  // 40 / 40 = 1
  const auto half = SelectReconstructionPairs({Ids(0, 100), Ids(80, 40)}, o);
  ASSERT_EQ(half.size(), 1u);
  EXPECT_DOUBLE_EQ(half[0].overlap, 0.5);
}

TEST(SelectReconstructionPairs, CapsPairsPerImageSpreadAndDeterministic) {
  // A ring of 30 images, each overlapping its neighbours at varied amounts.
  std::vector<std::vector<int64_t>> points;
  for (int i = 0; i < 30; ++i) points.push_back(Ids(i * 13, 100));
  ReconstructionPairOptions o;
  o.max_pairs_per_image = 3;
  const auto a = SelectReconstructionPairs(points, o);
  const auto b = SelectReconstructionPairs(points, o);
  ASSERT_EQ(a.size(), b.size());
  for (size_t k = 0; k < a.size(); ++k) {
    EXPECT_EQ(a[k].image0, b[k].image0);
    EXPECT_EQ(a[k].image1, b[k].image1);
  }
  std::vector<int> count(30, 0);
  std::set<double> overlaps;
  for (const auto& p : a) ++count[p.image0], ++count[p.image1], overlaps.insert(p.overlap);
  for (int c : count) EXPECT_LE(c, 3);
  EXPECT_GE(a.size(), 30u);
  // Candidates have overlaps 0.61, 0.48, 0.35, 0.22; the choice spans them.
  EXPECT_GE(overlaps.size(), 3u);
}

TEST(PinholeFromColmap, ShiftsThePrincipalPointAndRefusesDistortion) {
  ReconstructionPairOptions o;
  const PinholeCamera p = PinholeFromColmap(1, {"PINHOLE", 640, 480, {500, 510, 320.5, 240.5}}, o);
  EXPECT_DOUBLE_EQ(p.fx, 500);
  EXPECT_DOUBLE_EQ(p.fy, 510);
  EXPECT_DOUBLE_EQ(p.cx, 320);  // COLMAP's centre of pixel (0, 0) is (0.5, 0.5)
  EXPECT_DOUBLE_EQ(p.cy, 240);
  const PinholeCamera s =
      PinholeFromColmap(2, {"SIMPLE_RADIAL", 640, 480, {400, 300, 200, 0.01}}, o);
  EXPECT_DOUBLE_EQ(s.fy, 400);
  EXPECT_DOUBLE_EQ(s.cx, 299.5);
  try {
    PinholeFromColmap(7, {"OPENCV", 640, 480, {400, 400, 320, 240, -0.2, 0, 0, 0}}, o);
    FAIL() << "distortion accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("camera 7"), std::string::npos) << e.what();
  }
  o.allow_distortion = true;
  EXPECT_NO_THROW(
      PinholeFromColmap(7, {"OPENCV", 640, 480, {400, 400, 320, 240, -0.2, 0, 0, 0}}, o));
  EXPECT_THROW(PinholeFromColmap(3, {"FISHEYE", 640, 480, {400, 320, 240, 0}}, o), Error);
  EXPECT_THROW(PinholeFromColmap(3, {"PINHOLE", 640, 480, {400, 320, 240}}, o), Error);
}

// A tilted plane n·X = d in camera coordinates, seen by K.
struct Plane {
  double fx = 300, fy = 300, cx = 159.5, cy = 119.5;
  double n[3] = {0.2, -0.1, 1.0};
  double d = 5;
  double DepthAt(double u, double v) const {
    const double rx = (u - cx) / fx, ry = (v - cy) / fy;
    return d / (n[0] * rx + n[1] * ry + n[2]);
  }
};

std::vector<ProjectedPoint> PlanePoints(const Plane& plane, int count, int width, int height) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> ux(-0.5, width - 0.5), uy(-0.5, height - 0.5);
  std::vector<ProjectedPoint> points;
  for (int i = 0; i < count; ++i) {
    const double u = ux(rng), v = uy(rng);
    points.push_back({u, v, plane.DepthAt(u, v)});
  }
  return points;
}

TEST(DepthFromPoints, DenseIsExactOnAPlane) {
  const Plane plane;
  const int w = 320, h = 240;
  ReconstructionPairOptions o;
  o.depth = ReconstructionDepth::kDense;
  const torch::Tensor depth = DepthFromPoints(PlanePoints(plane, 800, w, h), w, h, o);
  auto a = depth.accessor<float, 2>();
  int64_t filled = 0;
  double worst = 0;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (a[y][x] == 0) continue;
      ++filled;
      const double truth = plane.DepthAt(x, y);
      worst = std::max(worst, std::abs(a[y][x] - truth) / truth);
    }
  }
  EXPECT_LT(worst, 1e-6);
  EXPECT_GT(filled, w * h * 0.8);  // 800 points: triangles of about 10 px
}

TEST(DepthFromPoints, DenseSkipsLongEdgesAndDepthJumps) {
  ReconstructionPairOptions o;
  o.depth = ReconstructionDepth::kDense;
  // One triangle of 20 px edges: filled; with an edge bound of 10: empty.
  std::vector<ProjectedPoint> tri = {{10, 10, 2}, {30, 10, 2}, {10, 30, 2}};
  EXPECT_GT(DepthFromPoints(tri, 64, 64, o).gt(0).sum().item<int64_t>(), 100);
  o.max_triangle_edge = 10;
  EXPECT_EQ(DepthFromPoints(tri, 64, 64, o).gt(0).sum().item<int64_t>(), 0);
  o.max_triangle_edge = 32;
  tri[2].depth = 2.5;  // ratio 1.25 > 1.15: a depth jump (an occluding edge)
  EXPECT_EQ(DepthFromPoints(tri, 64, 64, o).gt(0).sum().item<int64_t>(), 0);
}

TEST(DepthFromPoints, SparseSplatsAndNearestWins) {
  ReconstructionPairOptions o;
  o.depth = ReconstructionDepth::kSparse;
  o.splat_radius = 2;
  const torch::Tensor d = DepthFromPoints({{10, 10, 3}, {12, 10, 2}, {40, 40, -1}}, 64, 64, o);
  auto a = d.accessor<float, 2>();
  EXPECT_FLOAT_EQ(a[10][10], 2);  // both cover it: the nearer wins
  EXPECT_FLOAT_EQ(a[10][8], 3);
  EXPECT_FLOAT_EQ(a[12][12], 2);
  EXPECT_EQ(a[10][5], 0);
  EXPECT_EQ(a[40][40], 0);  // behind the camera
  int64_t expected = 0;     // pixels within 2.5 px of either point
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 64; ++x) {
      expected += (x - 10) * (x - 10) + (y - 10) * (y - 10) <= 6.25 ||
                  (x - 12) * (x - 12) + (y - 10) * (y - 10) <= 6.25;
    }
  }
  EXPECT_EQ(d.gt(0).sum().item<int64_t>(), expected);
}

// A COLMAP text model of a fronto-parallel plane Z = 10 seen by three cameras
// translated along x (identity rotations), PINHOLE f = 100, 320x240, and grey
// images of that size.
struct TinyModel {
  fs::path dir, images;
};

TinyModel WriteTinyModel(const std::string& name, double k1 = 0, const std::string& model = "") {
  TinyModel m;
  m.dir = fs::path(testing::TempDir()) / (name + "_model");
  m.images = fs::path(testing::TempDir()) / (name + "_images");
  fs::remove_all(m.dir);
  fs::remove_all(m.images);
  fs::create_directories(m.dir);
  fs::create_directories(m.images);
  const int w = 320, h = 240;
  if (model.empty() && k1 == 0) {
    std::ofstream(m.dir / "cameras.txt")
        << "# Camera list\n1 PINHOLE 320 240 100 100 160.5 120.5\n";
  } else {
    std::ofstream(m.dir / "cameras.txt") << "1 " << (model.empty() ? "SIMPLE_RADIAL" : model)
                                         << " 320 240 100 160.5 120.5 " << k1 << "\n";
  }
  // Camera centres at x = 0, 10, 20: each view sees 32 of the 52 columns of
  // points, the 32 columns seen at least twice have 3-D points.
  const double tx[3] = {0, -10, -20};
  std::vector<std::array<double, 3>> X;
  for (int y = -11; y <= 11; ++y) {
    for (int x = -16; x <= 35; ++x) X.push_back({x + 0.25, y + 0.25, 10});
  }
  auto project = [&](int i, size_t p, double* u, double* v) {
    *u = 100 * (X[p][0] + tx[i]) / 10 + 160;
    *v = 100 * X[p][1] / 10 + 120;
    return *u >= 0 && *u <= w - 1 && *v >= 0 && *v <= h - 1;
  };
  std::vector<int> seen(X.size(), 0);
  for (int i = 0; i < 3; ++i) {
    for (size_t p = 0; p < X.size(); ++p) {
      double u, v;
      seen[p] += project(i, p, &u, &v);
    }
  }
  std::ofstream images(m.dir / "images.txt");
  std::ofstream points(m.dir / "points3D.txt");
  std::vector<std::vector<std::pair<int, int>>> tracks(X.size());
  for (int i = 0; i < 3; ++i) {
    const std::string file = "view" + std::to_string(i) + ".png";
    images << i + 1 << " 1 0 0 0 " << tx[i] << " 0 0 1 " << file << "\n";
    int k = 0;
    for (size_t p = 0; p < X.size(); ++p) {
      double u, v;
      if (!project(i, p, &u, &v)) continue;
      // COLMAP pixels (+0.5); a point seen once has no 3-D point.
      images << u + 0.5 << " " << v + 0.5 << " "
             << (seen[p] >= 2 ? static_cast<int64_t>(p + 1) : -1) << " ";
      if (seen[p] >= 2) tracks[p].push_back({i + 1, k});
      ++k;
    }
    images << "\n";
    cv::Mat grey(h, w, CV_8U);
    cv::randu(grey, 0, 255);
    cv::imwrite((m.images / file).string(), grey);
  }
  for (size_t p = 0; p < X.size(); ++p) {
    if (tracks[p].size() < 2) continue;
    points << p + 1 << " " << X[p][0] << " " << X[p][1] << " " << X[p][2] << " 128 128 128 0.5";
    for (const auto& [im, idx] : tracks[p]) points << " " << im << " " << idx;
    points << "\n";
  }
  return m;
}

TEST(PairsFromReconstruction, PlaneModelGivesExactDepthPoseAndShiftedK) {
  const TinyModel m = WriteTinyModel("plane");
  ReconstructionPairOptions o;
  o.max_side = 0;
  const ReconstructionPairsResult r = PairsFromReconstruction(m.dir, m.images, o);
  // Points of a view = those with a 3-D point (seen twice): 22, 32, 22
  // columns; neighbours share all of the smaller view's (overlap 1, too
  // close), views 0 and 2 share 12 columns: 12 / 22.
  ASSERT_EQ(r.set.size(), 1);
  EXPECT_NEAR(r.pairs[0].overlap, 12.0 / 22, 1e-12);
  for (const auto& pair : r.pairs) {
    EXPECT_GE(pair.overlap, 0.1);
    EXPECT_LE(pair.overlap, 0.7);
  }
  const DepthPairRecord& p = r.set.pairs[0];
  EXPECT_EQ(p.name, "view0.png view2.png");
  auto K = p.K0.accessor<double, 2>();
  EXPECT_DOUBLE_EQ(K[0][2], 160);
  EXPECT_DOUBLE_EQ(K[1][2], 120);
  // Plane Z = 10: dense depth is 10 wherever it is filled.
  const auto valid = p.depth0 > 0;
  EXPECT_GT(valid.to(torch::kDouble).mean().item<double>(), 0.5);
  EXPECT_LT((p.depth0.masked_select(valid) - 10).abs().max().item<double>(), 1e-5);
  // T_0to1 = T1 · T0⁻¹: a translation by tx1 − tx0.
  const double shift = -20.0;
  auto T = p.T_0to1.accessor<double, 2>();
  EXPECT_NEAR(T[0][3], shift, 1e-12);
  EXPECT_NEAR(T[0][0], 1, 1e-12);
  EXPECT_EQ(p.image0.scalar_type(), torch::kUInt8);
  // Resizing to 160 long side halves the images; K follows.
  o.max_side = 160;
  const auto small = PairsFromReconstruction(m.dir, m.images, o);
  EXPECT_EQ(small.set.pairs[0].image0.size(1), 160);
  EXPECT_EQ(small.set.pairs[0].image0.size(0), 120);
}

TEST(PairsFromReconstruction, SparseDepthAtTheProjectedPoints) {
  const TinyModel m = WriteTinyModel("sparse");
  ReconstructionPairOptions o;
  o.max_side = 0;
  o.depth = ReconstructionDepth::kSparse;
  const auto r = PairsFromReconstruction(m.dir, m.images, o);
  ASSERT_GE(r.set.size(), 1);
  // Point (0.25, 0.25, 10) projects to (162.5, 122.5) in view 0 (rcm pixels).
  auto d = r.set.pairs[0].depth0.accessor<float, 2>();
  EXPECT_FLOAT_EQ(d[122][162], 10);
  EXPECT_FLOAT_EQ(d[123][163], 10);
}

TEST(PairsFromReconstruction, ErrorsNameTheCulprit) {
  const TinyModel m = WriteTinyModel("errors");
  auto expect_error = [](const std::function<void()>& f, const std::string& needle) {
    try {
      f();
      ADD_FAILURE() << "no error, expected '" << needle << "'";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  ReconstructionPairOptions o;
  // No pair in range.
  ReconstructionPairOptions narrow = o;
  narrow.min_overlap = 0.9;
  narrow.max_overlap = 0.95;
  expect_error([&] { PairsFromReconstruction(m.dir, m.images, narrow); }, "no image pair");
  // A missing image.
  fs::rename(m.images / "view2.png", m.images / "moved.png");
  expect_error([&] { PairsFromReconstruction(m.dir, m.images, o); },
               "image view2.png of the model is missing");
  fs::rename(m.images / "moved.png", m.images / "view2.png");
  // A corrupt line.
  { std::ofstream(m.dir / "points3D.txt", std::ios::app) << "77 1 2 x 0 0 0 0.5 1 0 2 0\n"; }
  expect_error([&] { PairsFromReconstruction(m.dir, m.images, o); }, "points3D.txt line");
  // A missing model file.
  fs::remove(m.dir / "points3D.txt");
  expect_error([&] { PairsFromReconstruction(m.dir, m.images, o); }, "has no points3D.txt");
  // Strong distortion.
  const TinyModel distorted = WriteTinyModel("distorted", -0.2);
  expect_error([&] { PairsFromReconstruction(distorted.dir, distorted.images, o); }, "camera 1");
  o.allow_distortion = true;
  EXPECT_NO_THROW(PairsFromReconstruction(distorted.dir, distorted.images, o));
}

}  // namespace
}  // namespace rcm
