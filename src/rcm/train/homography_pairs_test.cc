#include "rcm/train/homography_pairs.h"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <string>

#include "rcm/train/supervision.h"
#include "rcm/util/check.h"
#include "rcm/train/test_photos.h"

namespace rcm {
namespace {


using testing::SmoothPhoto;

std::shared_ptr<const PhotoPack> Pack(std::vector<torch::Tensor> photos) {
  auto pack = std::make_shared<PhotoPack>();
  for (size_t i = 0; i < photos.size(); ++i) {
    PackedPhoto p;
    p.name = "photo_" + std::to_string(i) + ".png";
    p.folder = "synthetic";
    p.pixels = photos[i];
    pack->photos.push_back(p);
  }
  return pack;
}

// Mean |image1 − image0 warped by H| over the pixels of image 1 whose
// pre-image lies well inside image 0.
double WarpError(const TrainingPair& pair, const torch::Tensor& H) {
  const int64_t h = pair.image1.size(1), w = pair.image1.size(2);
  const auto H_1to0 = torch::inverse(H.to(torch::kDouble));
  const auto warped = WarpImage(pair.image0[0], H_1to0, h, w)[0];
  const auto ys = torch::arange(h, torch::kDouble), xs = torch::arange(w, torch::kDouble);
  const auto grid = torch::meshgrid({ys, xs}, "ij");
  const auto pts = torch::stack({grid[1].flatten(), grid[0].flatten(),
                                 torch::ones({h * w}, torch::kDouble)});
  const auto q = torch::matmul(H_1to0, pts);
  const auto x = q[0] / q[2], y = q[1] / q[2];
  const auto inside = ((x > 2) & (x < w - 3) & (y > 2) & (y < h - 3) & (q[2] > 0)).view({h, w});
  EXPECT_GT(inside.sum().item<int64_t>(), h * w / 100) << "too little overlap";
  return (warped - pair.image1[0]).abs().masked_select(inside).mean().item<double>();
}

HomographyPairOptions Exact(double max_scale) {
  HomographyPairOptions o;
  o.photometric = false;
  o.max_scale = max_scale;
  return o;
}

TEST(HomographyPairs, HomographyMapsImage0OntoImage1) {
  HomographyPairSource source(Pack({SmoothPhoto(600, 800, 24, 1)}), Exact(1.5));
  auto gen = at::detail::createCPUGenerator(42);
  at::Generator g(gen);
  for (int trial = 0; trial < 6; ++trial) {
    const GeneratedHomographyPair hp = source.Generate(0, g);
    const TrainingPair& pair = hp.pair;
    ASSERT_EQ(pair.image0.sizes(), torch::IntArrayRef({1, 240, 320}));
    ASSERT_EQ(pair.image1.sizes(), torch::IntArrayRef({1, 240, 320}));
    ASSERT_TRUE(pair.geometry.has_homography());
    const auto H = pair.geometry.H_0to1;
    const double err = WarpError(pair, H);
    EXPECT_LT(err, 0.01) << "trial " << trial << " scale " << hp.info.scale;
    // A homography 2 px off is clearly worse: the test can see errors.
    const auto shift = torch::tensor({1.0, 0.0, 2.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0},
                                     torch::kDouble).view({3, 3});
    EXPECT_GT(WarpError(pair, torch::matmul(shift, H)), 3 * err + 0.005) << trial;
  }
}

TEST(HomographyPairs, LargeScaleChangesAreExactToo) {
  HomographyPairSource source(Pack({SmoothPhoto(768, 1024, 40, 2)}), Exact(6.0));
  at::Generator g = at::detail::createCPUGenerator(7);
  int large = 0;
  for (int trial = 0; trial < 12; ++trial) {
    const GeneratedHomographyPair hp = source.Generate(0, g);
    if (std::max(hp.info.scale, 1 / hp.info.scale) < 3) continue;
    ++large;
    EXPECT_LT(WarpError(hp.pair, hp.pair.geometry.H_0to1), 0.02) << "scale " << hp.info.scale;
    // The zoomed view samples the photo at about its native resolution, or
    // the wide view already spans most of the photo (no needless upsampling).
    const double zoomed =
        std::min(hp.info.photo_px_per_output_px[0], hp.info.photo_px_per_output_px[1]);
    const double wide_footprint = std::max(hp.info.photo_px_per_output_px[0],
                                           hp.info.photo_px_per_output_px[1]) * 320;
    EXPECT_TRUE(zoomed > 0.79 || wide_footprint > 0.6 * 1024)
        << "scale " << hp.info.scale << " zoomed " << zoomed << " wide " << wide_footprint;
  }
  EXPECT_GT(large, 2);
}

TEST(HomographyPairs, ScaleDistributionIsSymmetric) {
  HomographyPairSource source(Pack({SmoothPhoto(384, 512, 16, 3)}), Exact(6.0));
  at::Generator g = at::detail::createCPUGenerator(11);
  const int n = 300;
  double sum = 0, lo = 1, hi = 1;
  int up = 0;
  for (int i = 0; i < n; ++i) {
    const GeneratedHomographyPair hp = source.Generate(0, g);
    const double s = hp.info.scale;
    sum += std::log(s);
    lo = std::min(lo, s);
    hi = std::max(hi, s);
    up += s > 1;
    // The homography has that scale: sqrt|det J| of H at the centre of the
    // zoomed view (perspective changes it locally, not by much there).
    const auto H = hp.pair.geometry.H_0to1;
    auto apply = [](const torch::Tensor& M, double x, double y) {
      const auto v = torch::matmul(M, torch::tensor({x, y, 1.0}, torch::kDouble));
      return std::array<double, 2>{(v[0] / v[2]).item<double>(), (v[1] / v[2]).item<double>()};
    };
    const auto p0 = s >= 1 ? apply(torch::inverse(H), 159.5, 119.5)
                           : std::array<double, 2>{159.5, 119.5};
    const auto c = apply(H, p0[0], p0[1]), dx = apply(H, p0[0] + 1, p0[1]),
               dy = apply(H, p0[0], p0[1] + 1);
    const double det = (dx[0] - c[0]) * (dy[1] - c[1]) - (dx[1] - c[1]) * (dy[0] - c[0]);
    ASSERT_GT(det, 0);
    EXPECT_NEAR(0.5 * std::log(det), std::log(s), 0.15) << i;
  }
  EXPECT_NEAR(sum / n, 0.0, 0.25);  // log-uniform on [−log 6, log 6]: std ≈ 1.03 / sqrt(n)
  EXPECT_GT(up, n * 0.4);
  EXPECT_LT(up, n * 0.6);
  EXPECT_GT(hi, 5.0);
  EXPECT_LT(lo, 1 / 5.0);
}

// min_scale keeps every pair's scale change in [min, max] (both directions,
// about equally often) and the homographies exact; it is checked.
TEST(HomographyPairs, MinScaleBoundsTheScaleChangeFromBelow) {
  HomographyPairOptions o = Exact(6.0);
  o.min_scale = 2.0;
  HomographyPairSource source(Pack({SmoothPhoto(768, 1024, 40, 2)}), o);
  at::Generator g = at::detail::createCPUGenerator(5);
  int up = 0;
  const int n = 40;
  for (int i = 0; i < n; ++i) {
    const GeneratedHomographyPair hp = source.Generate(0, g);
    const double zoom = std::max(hp.info.scale, 1 / hp.info.scale);
    EXPECT_GE(zoom, 2.0 - 1e-9) << i;
    EXPECT_LE(zoom, 6.0 + 1e-9) << i;
    up += hp.info.scale > 1;
    if (i < 6) {
      EXPECT_LT(WarpError(hp.pair, hp.pair.geometry.H_0to1), 0.02) << zoom;
    }
  }
  EXPECT_GT(up, n / 4);
  EXPECT_LT(up, 3 * n / 4);
  o.min_scale = 7.0;
  EXPECT_THROW(o.Check(), Error);
  o.min_scale = 0.5;
  EXPECT_THROW(o.Check(), Error);
}

TEST(HomographyPairs, DeterministicGivenGenerator) {
  HomographyPairSource source(Pack({SmoothPhoto(300, 400, 16, 4), SmoothPhoto(321, 481, 16, 5)}));
  at::Generator a = at::detail::createCPUGenerator(5), b = at::detail::createCPUGenerator(5),
                c = at::detail::createCPUGenerator(6);
  const TrainingPair pa = source.Get(1, a), pb = source.Get(1, b), pc = source.Get(1, c);
  EXPECT_TRUE(torch::equal(pa.image0, pb.image0));
  EXPECT_TRUE(torch::equal(pa.image1, pb.image1));
  EXPECT_TRUE(torch::equal(pa.geometry.H_0to1, pb.geometry.H_0to1));
  EXPECT_FALSE(torch::equal(pa.geometry.H_0to1, pc.geometry.H_0to1));
  EXPECT_EQ(pa.name, "photo_1.png");
  // Photometric changes: in range, independent per image.
  EXPECT_GE(pa.image0.min().item<float>(), 0.0f);
  EXPECT_LE(pa.image0.max().item<float>(), 1.0f);
  EXPECT_EQ(pa.image0.scalar_type(), torch::kFloat);
  EXPECT_EQ(source.size(), 2);
  EXPECT_NE(source.Describe().find("2 photos"), std::string::npos);
}

TEST(HomographyPairs, PhotometricChangesEachImage) {
  PhotometricOptions o;
  o.blur_probability = 1;
  o.noise_probability = 1;
  const auto img = SmoothPhoto(64, 64, 8, 9).to(torch::kFloat).unsqueeze(0) / 255;
  at::Generator g = at::detail::createCPUGenerator(1);
  const auto a = ApplyPhotometric(img, o, g), b = ApplyPhotometric(img, o, g);
  EXPECT_EQ(a.sizes(), img.sizes());
  EXPECT_GT((a - img).abs().mean().item<double>(), 0.005);
  EXPECT_GT((a - b).abs().mean().item<double>(), 0.005);
  EXPECT_GE(a.min().item<float>(), 0.0f);
  EXPECT_LE(a.max().item<float>(), 1.0f);
}

TEST(HomographyPairs, Errors) {
  HomographyPairSource source(Pack({SmoothPhoto(100, 400, 16, 1)}));
  at::Generator g = at::detail::createCPUGenerator(1);
  try {
    source.Get(0, g);
    ADD_FAILURE() << "expected an error for a 400x100 photo";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("photo photo_0.png (in synthetic) is 400x100, too small for the crop"),
              std::string::npos)
        << m;
  }
  EXPECT_THROW(source.Get(1, g), Error);
  HomographyPairOptions bad;
  bad.width = 330;
  EXPECT_THROW(HomographyPairSource(Pack({SmoothPhoto(300, 300, 16, 1)}), bad), Error);
  EXPECT_THROW(HomographyPairSource(std::make_shared<PhotoPack>()), Error);
}

// helper-4's supervision on generated pairs: moderate scale changes give many
// coarse GT matches for keypoints spread over the source image.
TEST(HomographyPairs, SupervisionFindsManyCoarseMatches) {
  HomographyPairOptions o;
  o.max_scale = 2.0;
  HomographyPairSource source(Pack({SmoothPhoto(480, 640, 16, 8)}), o);
  at::Generator g = at::detail::createCPUGenerator(3);
  const auto ys = torch::arange(4, 240, 8, torch::kFloat), xs = torch::arange(4, 320, 8, torch::kFloat);
  const auto grid = torch::meshgrid({ys, xs}, "ij");
  const auto keypoints = torch::stack({grid[1].flatten(), grid[0].flatten()}, 1);
  for (int trial = 0; trial < 5; ++trial) {
    const GeneratedHomographyPair hp = source.Generate(0, g);
    const TrainingPair& pair = hp.pair;
    for (const bool switched : {false, true}) {
      const PairTargets t = SupervisePair(pair.geometry, switched, keypoints, {240, 320},
                                          SupervisionOptions{}, at::detail::createCPUGenerator(0));
      const double share = t.coarse.i_ids.size(0) / static_cast<double>(keypoints.size(0));
      EXPECT_GT(share, 0.25) << "trial " << trial << " switched " << switched;
      EXPECT_TRUE(t.switch_.valid);
      // The switch label follows the drawn scale (image 1 larger → switch).
      if (std::abs(std::log(hp.info.scale)) > std::log(1.3)) {
        EXPECT_EQ(t.switch_.switch_, hp.info.scale > 1) << "scale " << hp.info.scale;
      }
    }
  }
}

}  // namespace
}  // namespace rcm
