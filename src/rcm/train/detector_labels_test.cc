#include "rcm/train/detector_labels.h"

#include <gtest/gtest.h>

#include "rcm/train/losses.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

// A bright axis-aligned rectangle on a dark background: its four corners are
// the only corners.
torch::Tensor RectangleImage(int64_t h, int64_t w, int64_t top, int64_t left, int64_t bottom,
                             int64_t right) {
  auto img = torch::full({1, 1, h, w}, 0.1f);
  img.index_put_({0, 0, torch::indexing::Slice(top, bottom), torch::indexing::Slice(left, right)},
                 0.9f);
  return img;
}

// (x, y) of every labelled corner.
std::vector<std::pair<int64_t, int64_t>> LabelledPixels(const torch::Tensor& labels, int cell) {
  std::vector<std::pair<int64_t, int64_t>> out;
  const auto l = labels[0];
  for (int64_t i = 0; i < l.size(0); ++i) {
    for (int64_t j = 0; j < l.size(1); ++j) {
      const int64_t k = l[i][j].item<int64_t>();
      if (k < cell * cell) out.emplace_back(j * cell + k % cell, i * cell + k / cell);
    }
  }
  return out;
}

TEST(CornerLabels, FindsTheFourCornersOfARectangle) {
  DetectorLabelOptions o;
  const auto img = RectangleImage(64, 96, 16, 24, 48, 72);
  const auto labels = CornerLabels(img, o);
  ASSERT_EQ(labels.sizes(), (torch::IntArrayRef{1, 8, 12}));
  const auto px = LabelledPixels(labels, 8);
  ASSERT_EQ(px.size(), 4u);
  // Corners of the bright region [24, 72) × [16, 48): the smoothed structure
  // tensor peaks about 1.5 px inside each corner, along the diagonal (a bias
  // that does not matter to RCM: the ground truth warps whatever point the
  // detector picks).
  const std::pair<double, double> expected[] = {{23.5, 15.5}, {71.5, 15.5}, {23.5, 47.5}, {71.5, 47.5}};
  for (const auto& e : expected) {
    double best = 1e9;
    for (const auto& p : px) best = std::min(best, std::hypot(p.first - e.first, p.second - e.second));
    EXPECT_LE(best, 2.5) << "no label near corner (" << e.first << ", " << e.second << ")";
  }
}

TEST(CornerLabels, FlatImageAndInvalidRegionHaveNoCorners) {
  DetectorLabelOptions o;
  const auto flat = torch::full({2, 1, 32, 32}, 0.5f);
  EXPECT_TRUE(CornerLabels(flat, o).eq(64).all().item<bool>());
  // The rectangle lies in the padding: valid region 32×32 of a 64×96 image.
  const auto img = RectangleImage(64, 96, 40, 48, 56, 88);
  EXPECT_TRUE(CornerLabels(img, o, {{32, 32}}).eq(64).all().item<bool>());
  EXPECT_FALSE(CornerLabels(img, o).eq(64).all().item<bool>());
}

TEST(CornerLabels, RejectsBadInput) {
  DetectorLabelOptions o;
  testing::ExpectError([&] { CornerLabels(torch::zeros({1, 3, 32, 32}), o); }, "[B, 1, H, W]");
  testing::ExpectError([&] { CornerLabels(torch::zeros({1, 1, 30, 32}), o); }, "multiple of 8");
  o.cell = 0;
  testing::ExpectError([&] { CornerLabels(torch::zeros({1, 1, 32, 32}), o); }, "cell");
}

TEST(DetectorLoss, IsCrossEntropyOverCells) {
  auto labels = torch::full({1, 2, 3}, 64, torch::kLong);
  labels[0][1][2] = 5;
  // Logits that put all mass on the labels give ~0; uniform logits log(65).
  auto confident = torch::full({1, 65, 2, 3}, -30.f);
  confident.select(1, 64).fill_(30.f);
  confident[0][64][1][2] = -30.f;
  confident[0][5][1][2] = 30.f;
  EXPECT_LT(ComputeDetectorLoss(confident, labels).item<double>(), 1e-6);
  EXPECT_NEAR(ComputeDetectorLoss(torch::zeros({1, 65, 2, 3}), labels).item<double>(),
              std::log(65.0), 1e-5);
  testing::ExpectError([&] { ComputeDetectorLoss(torch::zeros({1, 65, 2, 4}), labels); },
                       "disagree");
}

}  // namespace
}  // namespace rcm
