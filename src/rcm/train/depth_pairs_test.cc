#include "rcm/train/depth_pairs.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <memory>
#include <string>

#include "rcm/train/supervision.h"
#include "rcm/util/check.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

using torch::indexing::Slice;

// A scene of a textured plane z = kPlaneZ (world = camera-0 frame) and,
// optionally, a textured axis-aligned box in front of it, ray cast in torch.
constexpr double kPlaneZ = 4.0;
const double kBoxLo[3] = {-0.5, -0.4, 2.4};
const double kBoxHi[3] = {0.3, 0.4, 3.2};
constexpr int64_t kH = 128, kW = 160;

torch::Tensor Intrinsics() {
  return torch::tensor({150.0, 0.0, 79.5, 0.0, 150.0, 63.5, 0.0, 0.0, 1.0}, torch::kDouble)
      .view({3, 3});
}

// Rotation about y by `angle` and a translation: T_0to1 maps camera-0 points
// to camera-1 points (X1 = R X0 + t).
torch::Tensor Pose(double angle, double tx, double ty, double tz) {
  const double c = std::cos(angle), s = std::sin(angle);
  return torch::tensor({c, 0.0, s, tx, 0.0, 1.0, 0.0, ty, -s, 0.0, c, tz, 0.0, 0.0, 0.0, 1.0},
                       torch::kDouble)
      .view({4, 4});
}

// Slab test: entry distance of rays (origin o [3], directions d [N, 3]) into
// the box, +inf where they miss.
torch::Tensor BoxHit(const torch::Tensor& o, const torch::Tensor& d) {
  auto t_near = torch::full({d.size(0)}, -1e30, torch::kDouble);
  auto t_far = torch::full({d.size(0)}, 1e30, torch::kDouble);
  for (int a = 0; a < 3; ++a) {
    const auto da = d.select(1, a);
    const auto safe = torch::where(da.abs() < 1e-12, torch::full_like(da, 1e-12), da);
    const auto t1 = (kBoxLo[a] - o[a].item<double>()) / safe;
    const auto t2 = (kBoxHi[a] - o[a].item<double>()) / safe;
    t_near = torch::maximum(t_near, torch::minimum(t1, t2));
    t_far = torch::minimum(t_far, torch::maximum(t1, t2));
  }
  const auto hit = (t_near <= t_far) & (t_near > 0);
  return torch::where(hit, t_near, torch::full_like(t_near, INFINITY));
}

double Texture(double u, double v) {
  return 0.5 + 0.25 * std::sin(9 * u) * std::cos(7 * v) + 0.2 * std::sin(23 * u + 17 * v);
}

struct View {
  torch::Tensor image;  // [H, W] uint8
  torch::Tensor depth;  // [H, W] float32, camera z
};

// Renders camera `T_world_to_cam` (world = camera 0).
View Render(const torch::Tensor& T_world_to_cam, bool with_box) {
  const auto K = Intrinsics();
  const auto R = T_world_to_cam.index({Slice(0, 3), Slice(0, 3)});
  const auto t = T_world_to_cam.index({Slice(0, 3), 3});
  const auto C = -torch::matmul(R.t(), t);  // camera centre in the world
  const auto ys = torch::arange(kH, torch::kDouble), xs = torch::arange(kW, torch::kDouble);
  const auto grid = torch::meshgrid({ys, xs}, "ij");
  const auto pix = torch::stack(
      {grid[1].flatten(), grid[0].flatten(), torch::ones({kH * kW}, torch::kDouble)}, 1);
  const auto d_cam = torch::matmul(pix, torch::inverse(K).t());  // z = 1 in the camera
  const auto d = torch::matmul(d_cam, R);                        // world directions (Rᵀ d)
  // Distance along d (camera z, since d_cam.z = 1) to the plane and the box.
  const auto dz = d.select(1, 2);
  auto t_plane = (kPlaneZ - C[2].item<double>()) / dz;
  t_plane = torch::where(t_plane > 0, t_plane, torch::full_like(t_plane, INFINITY));
  const auto t_box = with_box ? BoxHit(C, d) : torch::full_like(t_plane, INFINITY);
  const auto t_hit = torch::minimum(t_plane, t_box);
  const auto X = C.unsqueeze(0) + d * t_hit.unsqueeze(1);
  auto Xa = X.accessor<double, 2>();
  auto tb = t_box.accessor<double, 1>();
  auto th = t_hit.accessor<double, 1>();
  auto image = torch::zeros({kH * kW}, torch::kUInt8);
  auto ia = image.accessor<uint8_t, 1>();
  for (int64_t i = 0; i < kH * kW; ++i) {
    if (!std::isfinite(th[i])) continue;
    const bool on_box = tb[i] == th[i];
    // Box faces get their own texture frequency (u, v over the box's x and y+z).
    const double value = on_box ? Texture(3 * Xa[i][0] + 1, 2 * (Xa[i][1] + Xa[i][2]))
                                : Texture(Xa[i][0], Xa[i][1]);
    ia[i] = static_cast<uint8_t>(std::clamp(value, 0.0, 1.0) * 255);
  }
  const auto depth = torch::where(torch::isfinite(t_hit), t_hit, torch::zeros_like(t_hit));
  return {image.view({kH, kW}), depth.to(torch::kFloat).view({kH, kW})};
}

DepthPairRecord Scene(bool with_box, const torch::Tensor& T_0to1) {
  const View v0 = Render(torch::eye(4, torch::kDouble), with_box);
  const View v1 = Render(T_0to1, with_box);
  return {"scene", v0.image, v1.image, v0.depth, v1.depth, Intrinsics(), Intrinsics(), T_0to1, {}};
}

// The plane's homography, image 0 → image 1: K1 (R + t nᵀ / d) K0⁻¹.
torch::Tensor PlaneHomography(const torch::Tensor& K0, const torch::Tensor& K1,
                              const torch::Tensor& T) {
  const auto R = T.index({Slice(0, 3), Slice(0, 3)});
  const auto t = T.index({Slice(0, 3), Slice(3, 4)});
  const auto n = torch::tensor({0.0, 0.0, 1.0}, torch::kDouble).view({1, 3});
  return torch::matmul(torch::matmul(K1, R + torch::matmul(t, n) / kPlaneZ), torch::inverse(K0));
}

torch::Tensor GridKeypoints(int64_t h, int64_t w, int64_t step) {
  const auto ys = torch::arange(2, h - 2, step, torch::kFloat);
  const auto xs = torch::arange(2, w - 2, step, torch::kFloat);
  const auto g = torch::meshgrid({ys, xs}, "ij");
  return torch::stack({g[1].flatten(), g[0].flatten()}, 1);
}

const torch::Tensor kPose = Pose(0.15, -0.5, 0.1, 0.2);

// Depth warps of a plane agree with the plane's homography; the resized pair
// (K scaled) too.
TEST(DepthPairs, PlaneDepthWarpMatchesHomography) {
  auto set = std::make_shared<DepthPairSet>();
  set->pairs.push_back(Scene(false, kPose));
  for (const int long_side : {160, 96}) {
    DepthPairOptions o;
    o.max_long_side = long_side;
    o.random_swap = false;
    DepthPairSource source(set, o);
    at::Generator g = at::detail::createCPUGenerator(0);
    const TrainingPair pair = source.Get(0, g);
    const auto& geo = pair.geometry;
    ASSERT_TRUE(geo.has_depth());
    const int64_t h = pair.image0.size(1), w = pair.image0.size(2);
    EXPECT_EQ(w, long_side);
    EXPECT_EQ(h % 16, 0);
    const auto kp = GridKeypoints(h, w, 3);
    const Warp by_depth = WarpPoints(geo, kp, 0);
    const auto H = PlaneHomography(geo.K0, geo.K1, geo.T_0to1);
    const Warp by_h = WarpByHomography(kp, H, geo.size1);
    const auto both = by_depth.valid & by_h.valid;
    const int64_t n_both = both.sum().item<int64_t>();
    EXPECT_GT(n_both, kp.size(0) / 2) << long_side;
    // Agreement of the valid masks (only the depth map's nearest sampling at
    // the image border can differ).
    EXPECT_GT((by_depth.valid == by_h.valid).to(torch::kFloat).mean().item<double>(), 0.97);
    const auto diff = (by_depth.points - by_h.points).norm(2, 1).masked_select(both);
    // Keypoints at integer pixels of the stored size sample exact depth; after
    // resizing, nearest-neighbour depth is off by up to half a stored pixel.
    EXPECT_LT(diff.max().item<double>(), long_side == 160 ? 1e-2 : 1.0) << long_side;

    // Coarse GT from depth equals the one from the homography.
    const auto options = SupervisionOptions{};
    const PairTargets td = SupervisePair(geo, false, kp, {h, w}, options,
                                         at::detail::createCPUGenerator(0));
    const PairTargets th = SupervisePair(PairGeometry::FromHomography(H, geo.size0, geo.size1),
                                         false, kp, {h, w}, options,
                                         at::detail::createCPUGenerator(0));
    const double agree =
        (td.coarse.labels == th.coarse.labels).to(torch::kFloat).mean().item<double>();
    EXPECT_GT(agree, long_side == 160 ? 0.99 : 0.95) << long_side;
  }
}

// Points on the plane hidden by the box in view 1, and points leaving view 1,
// are dustbin labels; visible ones have matches.
TEST(DepthPairs, OccludedAndOutOfViewPointsAreDustbin) {
  const DepthPairRecord r = Scene(true, kPose);
  const auto geo = PairGeometry::FromDepth(r.depth0, r.depth1, r.K0, r.K1, r.T_0to1);
  const auto kp = GridKeypoints(kH, kW, 2);
  const PairTargets t = SupervisePair(geo, false, kp, {kH, kW}, SupervisionOptions{},
                                      at::detail::createCPUGenerator(0));
  const auto labels = t.coarse.labels;

  // Ground truth from the scene itself: the 3D point of each keypoint (from the
  // analytic depth), its projection in view 1 and whether the segment from
  // camera 1 to it passes through the box.
  const auto K = Intrinsics();
  const auto rounded = kp.round().to(torch::kLong);
  const auto z = r.depth0.index({rounded.select(1, 1), rounded.select(1, 0)}).to(torch::kDouble);
  const auto ph = torch::cat({rounded.to(torch::kDouble), torch::ones({kp.size(0), 1}, torch::kDouble)}, 1);
  const auto X0 = torch::matmul(ph, torch::inverse(K).t()) * z.unsqueeze(1);
  const auto R = r.T_0to1.index({Slice(0, 3), Slice(0, 3)});
  const auto tt = r.T_0to1.index({Slice(0, 3), 3});
  const auto X1 = torch::matmul(X0, R.t()) + tt;
  const auto p1 = torch::matmul(X1, K.t());
  const auto x1 = p1.select(1, 0) / p1.select(1, 2), y1 = p1.select(1, 1) / p1.select(1, 2);
  const auto margin = 3.0;
  const auto in_view = (x1 > margin) & (x1 < kW - 1 - margin) & (y1 > margin) & (y1 < kH - 1 - margin);
  const auto out_of_view = (x1 < -1) | (x1 > kW) | (y1 < -1) | (y1 > kH);
  const auto C1 = -torch::matmul(R.t(), tt);
  const auto dir = X0 - C1.unsqueeze(0);  // segment C1 → X0 at parameter 1
  const auto t_box = BoxHit(C1, dir);
  const auto on_plane = (z - kPlaneZ).abs() < 1e-3;
  // Hidden well inside the box's silhouette: the rays of camera 1 through the
  // projection ±1.5 px all hit the box (which lies in front of the plane).
  auto occluded = on_plane & (t_box < 1.0);
  for (const double ox : {-1.5, 1.5}) {
    for (const double oy : {-1.5, 1.5}) {
      const auto pix = torch::stack({x1 + ox, y1 + oy, torch::ones_like(x1)}, 1);
      const auto d_world = torch::matmul(torch::matmul(pix, torch::inverse(K).t()), R);
      occluded = occluded & torch::isfinite(BoxHit(C1, d_world));
    }
  }
  const auto visible = in_view & ~(t_box < 1.1) & (z > 0);

  const int64_t n_occluded = occluded.sum().item<int64_t>();
  const int64_t n_out = out_of_view.sum().item<int64_t>();
  ASSERT_GT(n_occluded, 50) << "the test scene must have occluded points";
  ASSERT_GT(n_out, 50) << "the test scene must have points leaving view 1";
  EXPECT_TRUE((labels.masked_select(out_of_view) == -1).all().item<bool>());
  EXPECT_TRUE((labels.masked_select(occluded) == -1).all().item<bool>());
  const double matched = (labels.masked_select(visible) >= 0).to(torch::kFloat).mean().item<double>();
  EXPECT_GT(matched, 0.98);
  // And the depth warp of visible points agrees with the analytic projection.
  const Warp warp = WarpPoints(geo, kp, 0);
  const auto err = (warp.points - torch::stack({x1, y1}, 1).to(torch::kFloat)).norm(2, 1);
  EXPECT_LT(err.masked_select(visible).max().item<double>(), 1e-2);
}

// Sparse depth (a reconstruction's points): a source point without depth,
// or one landing inside the target where the target has no depth, is
// unknown (kIgnoreLabel), not the dustbin; points with depth on both sides
// keep their labels, and out-of-view points stay dustbin.
TEST(DepthPairs, SparseDepthMakesPointsWithoutDepthUnknown) {
  const DepthPairRecord r = Scene(false, kPose);
  auto depth0 = r.depth0.clone(), depth1 = r.depth1.clone();
  depth0.narrow(1, 0, kW / 2).zero_();      // left half of view 0: no depth
  depth1.narrow(0, 0, kH / 2).zero_();      // top half of view 1: no depth
  const auto kp = GridKeypoints(kH, kW, 4);
  auto dense = PairGeometry::FromDepth(r.depth0, r.depth1, r.K0, r.K1, r.T_0to1);
  auto holes = PairGeometry::FromDepth(depth0, depth1, r.K0, r.K1, r.T_0to1);
  auto sparse = holes;
  sparse.sparse_depth = true;
  auto supervise = [&](const PairGeometry& g) {
    return SupervisePair(g, false, kp, {kH, kW}, SupervisionOptions{},
                         at::detail::createCPUGenerator(0))
        .coarse.labels;
  };
  const auto full = supervise(dense), reference = supervise(holes), l = supervise(sparse);
  const auto no_source_depth = kp.select(1, 0).round() < kW / 2;
  const Warp w = WarpPoints(dense, kp, 0);
  const auto lands_without_depth = w.valid & (w.points.select(1, 1).to(torch::kLong) < kH / 2);
  const auto unknown = no_source_depth | lands_without_depth;
  ASSERT_GT(unknown.sum().item<int64_t>(), 50);
  // The reference's rule sends them all to the dustbin ...
  EXPECT_TRUE((reference.masked_select(unknown) == -1).all().item<bool>());
  // ... sparse depth ignores them, and keeps every other label as dense depth gives it.
  EXPECT_TRUE((l.masked_select(unknown) == kIgnoreLabel).all().item<bool>());
  EXPECT_TRUE(torch::equal(l.masked_select(~unknown), full.masked_select(~unknown)));
  EXPECT_GT((l.masked_select(~unknown) == -1).sum().item<int64_t>(), 10);  // out of view
  EXPECT_GT((l >= 0).sum().item<int64_t>(), 50);
  // DepthPairSource marks its pairs sparse when asked.
  DepthPairSet set;
  set.pairs.push_back(r);
  DepthPairOptions o;
  o.sparse_depth = true;
  DepthPairSource source(std::make_shared<const DepthPairSet>(set), o);
  auto g = at::detail::createCPUGenerator(1);
  EXPECT_TRUE(source.Get(0, g).geometry.sparse_depth);
}

TEST(DepthPairs, PackRoundTripAndSwap) {
  const auto dir = testing::TempDir("depth_pack");
  const std::string path = (dir / "depth.pack.safetensors").string();
  DepthPairSet set;
  set.pairs.push_back(Scene(true, kPose));
  set.pairs.push_back(Scene(false, Pose(-0.1, 0.3, 0.0, -0.2)));
  set.pairs[1].name = "scene2";
  WriteDepthPack(path, set);
  auto read = std::make_shared<DepthPairSet>(ReadDepthPack(path));
  ASSERT_EQ(read->size(), 2);
  EXPECT_EQ(read->pairs[1].name, "scene2");
  EXPECT_TRUE(torch::equal(read->pairs[0].depth1, set.pairs[0].depth1));
  EXPECT_TRUE(torch::equal(read->pairs[0].T_0to1, set.pairs[0].T_0to1));

  DepthPairOptions o;
  o.max_long_side = 160;
  DepthPairSource source(read, o);
  EXPECT_NE(source.Describe().find("2 pairs"), std::string::npos);
  int swapped = 0;
  at::Generator g = at::detail::createCPUGenerator(3);
  for (int i = 0; i < 20; ++i) {
    const TrainingPair p = source.Get(1, g);
    const bool s = p.name.find("swapped") != std::string::npos;
    swapped += s;
    // Whatever the order, the geometry is consistent: warping image 0's
    // points with depth agrees with the (possibly inverted) plane homography.
    const auto& geo = p.geometry;
    const auto kp = GridKeypoints(kH, kW, 5);
    const Warp by_depth = WarpPoints(geo, kp, 0);
    // The plane is z = 4 in the recorded camera 0: swapped, the homography
    // is the inverse of the recorded one.
    const auto H_recorded =
        PlaneHomography(Intrinsics(), Intrinsics(), set.pairs[1].T_0to1);
    const Warp by_h =
        WarpByHomography(kp, s ? torch::inverse(H_recorded) : H_recorded, geo.size1);
    const auto both = by_depth.valid & by_h.valid;
    ASSERT_GT(both.sum().item<int64_t>(), 100);
    EXPECT_LT((by_depth.points - by_h.points).norm(2, 1).masked_select(both).max().item<double>(), 1e-2);
    EXPECT_TRUE(torch::equal(p.image0[0], (s ? set.pairs[1].image1 : set.pairs[1].image0).to(torch::kFloat) / 255.0));
  }
  EXPECT_GT(swapped, 3);
  EXPECT_LT(swapped, 17);
  std::filesystem::remove_all(dir);
}

TEST(DepthPairs, WrongSizeDepthIsAClearError) {
  DepthPairRecord r = Scene(false, kPose);
  r.depth1 = r.depth1.index({Slice(0, 64), Slice()}).contiguous();
  try {
    r.Check();
    ADD_FAILURE() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("depth map 1 is 160x64 (WxH) but image 1 is 160x128"),
              std::string::npos)
        << e.what();
  }
  auto set = std::make_shared<DepthPairSet>();
  set->pairs.push_back(r);
  EXPECT_THROW(DepthPairSource(set, DepthPairOptions{}), Error);
  const auto dir = testing::TempDir("depth_pack_bad");
  const std::string path = (dir / "bad.safetensors").string();
  EXPECT_THROW(WriteDepthPack(path, *set), Error);
  EXPECT_FALSE(std::filesystem::exists(path));
  EXPECT_THROW(WriteDepthPack(path, DepthPairSet{}), Error);
  r = Scene(false, kPose);
  r.depth0 = r.depth0.to(torch::kDouble);
  EXPECT_THROW(r.Check(), Error);
  std::filesystem::remove_all(dir);
}

TEST(DepthPairs, ScaleIntrinsicsFollowsPixelCentres) {
  // Halving 160x128: new pixel 0 covers old pixels 0 and 1, centre 0.5.
  const auto K = ScaleIntrinsics(Intrinsics(), {128, 160}, {64, 80});
  // The old principal point 79.5 (the image centre) stays the image centre.
  EXPECT_NEAR(K[0][2].item<double>(), 39.5, 1e-12);
  EXPECT_NEAR(K[1][2].item<double>(), 31.5, 1e-12);
  EXPECT_NEAR(K[0][0].item<double>(), 75.0, 1e-12);
  const ImageSize s = FitSize({683, 1024}, 640, 16);
  EXPECT_EQ(s.width, 640);
  EXPECT_EQ(s.height, 432);  // 426.9 → 432 (nearest multiple of 16)
  const ImageSize small = FitSize({100, 120}, 640, 16);
  EXPECT_EQ(small.width, 128);  // not shrunk; 120 rounds to the nearest multiple, 128
}

}  // namespace
}  // namespace rcm
