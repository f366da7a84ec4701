#include "rcm/eval/synthetic_homography_set.h"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "rcm/train/test_photos.h"
#include "rcm/util/check.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

using testing::ExpectError;
using testing::SmoothPhoto;
namespace fs = std::filesystem;

PhotoPack Pack(std::vector<std::pair<int, int>> sizes) {
  PhotoPack pack;
  uint64_t seed = 1;
  for (const auto& [h, w] : sizes) {
    PackedPhoto p;
    p.name = "photo" + std::to_string(seed) + ".png";
    p.pixels = SmoothPhoto(h, w, 24, seed++);
    pack.photos.push_back(p);
  }
  return pack;
}

std::string Bytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

class SyntheticHomographySetTest : public testing::TempDirTest {};

// Each pair is a folder in the HPatches layout, and its
// H_1_2 maps image 1 onto image 2 (the views are resampled exactly).
TEST_F(SyntheticHomographySetTest, WritesPairsInTheHPatchesLayout) {
  const PhotoPack pack = Pack({{600, 800}, {300, 400}, {720, 960}});
  for (const auto kind : {SyntheticPairKind::kViewpoint, SyntheticPairKind::kScale,
                          SyntheticPairKind::kIllumination}) {
    SyntheticHomographySetOptions o;
    o.kind = kind;
    o.count = 3;
    o.width = 320;
    o.height = 240;
    o.min_photo_side = 480;
    const fs::path dir = dir_ / SyntheticPairKindName(kind);
    const SyntheticHomographySet set = WriteSyntheticHomographySet(pack, dir, o);
    ASSERT_EQ(set.pairs.size(), 3u);
    EXPECT_EQ(set.photos_used, 2);  // the 300x400 photo is skipped
    EXPECT_EQ(set.photos_skipped, 1);
    // The benchmark's layout (rcm/eval/homography_benchmark.h reads it): one
    // folder per pair, with HPatches' subset prefix.
    const std::string prefix = kind == SyntheticPairKind::kViewpoint ? "v_synth_"
                               : kind == SyntheticPairKind::kScale   ? "s_synth_"
                                                                     : "i_synth_";
    for (size_t i = 0; i < set.pairs.size(); ++i) {
      const fs::path seq = dir / set.pairs[i].sequence;
      EXPECT_EQ(set.pairs[i].sequence, prefix + "00" + std::to_string(i));
      cv::Matx33d Hm;
      std::ifstream hf(seq / "H_1_2");
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) hf >> Hm(r, c);
      }
      ASSERT_TRUE(hf.good() || hf.eof()) << seq;
      const std::string image0 = (seq / "1.png").string(), image1 = (seq / "2.png").string();
      const std::string name = set.pairs[i].sequence;
      if (kind == SyntheticPairKind::kScale) {
        const double zoom = std::max(set.pairs[i].scale, 1 / set.pairs[i].scale);
        EXPECT_GE(zoom, 2.0);
        EXPECT_LE(zoom, 6.0);
      }
      if (kind == SyntheticPairKind::kIllumination) continue;  // photometry differs on purpose
      // Photometry is on, so compare structure: image 1 warped by H against
      // image 2, normalised, where the warp lands inside image 1.
      const cv::Mat a = cv::imread(image0, cv::IMREAD_GRAYSCALE);
      const cv::Mat b = cv::imread(image1, cv::IMREAD_GRAYSCALE);
      ASSERT_EQ(a.size(), cv::Size(320, 240));
      cv::Mat warped, mask;
      cv::Mat H(Hm);
      cv::warpPerspective(a, warped, H, b.size(), cv::INTER_LINEAR);
      cv::warpPerspective(cv::Mat(a.size(), CV_8UC1, cv::Scalar(255)), mask, H, b.size(),
                          cv::INTER_NEAREST);
      cv::erode(mask, mask, cv::Mat(), cv::Point(-1, -1), 3);
      ASSERT_GT(cv::countNonZero(mask), 500) << name;
      cv::Mat fw, fb;
      warped.convertTo(fw, CV_32F);
      b.convertTo(fb, CV_32F);
      cv::Scalar mw, sw, mb, sb;
      cv::meanStdDev(fw, mw, sw, mask);
      cv::meanStdDev(fb, mb, sb, mask);
      cv::Mat prod = (fw - mw[0]).mul(fb - mb[0]);
      const double corr = cv::mean(prod, mask)[0] / (sw[0] * sb[0] + 1e-9);
      EXPECT_GT(corr, 0.8) << name;  // a wrong H decorrelates the smooth texture
    }
    EXPECT_TRUE(fs::exists(dir / "set.json"));
  }
}

// Same pack, options and seed: the same bytes; another seed: other pairs.
TEST_F(SyntheticHomographySetTest, IsDeterministic) {
  const PhotoPack pack = Pack({{600, 800}});
  SyntheticHomographySetOptions o;
  o.count = 2;
  o.width = 320;
  o.height = 240;
  WriteSyntheticHomographySet(pack, dir_ / "a", o);
  WriteSyntheticHomographySet(pack, dir_ / "b", o);
  o.seed = 1;
  WriteSyntheticHomographySet(pack, dir_ / "c", o);
  for (const char* f : {"v_synth_000/1.png", "v_synth_001/2.png", "v_synth_001/H_1_2"}) {
    EXPECT_EQ(Bytes(dir_ / "a" / f), Bytes(dir_ / "b" / f)) << f;
    EXPECT_NE(Bytes(dir_ / "a" / f), Bytes(dir_ / "c" / f)) << f;
  }
}

TEST_F(SyntheticHomographySetTest, RefusesBadInput) {
  const PhotoPack small = Pack({{300, 400}});
  SyntheticHomographySetOptions o;
  o.count = 1;
  o.width = 320;
  o.height = 240;
  ExpectError([&] { WriteSyntheticHomographySet(small, dir_ / "x", o); },
              "shorter side of at least 480");
  const PhotoPack pack = Pack({{600, 800}});
  WriteSyntheticHomographySet(pack, dir_ / "set", o);
  ExpectError([&] { WriteSyntheticHomographySet(pack, dir_ / "set", o); },
              "already holds a synthetic set; pass --force");
  o.force = true;
  EXPECT_NO_THROW(WriteSyntheticHomographySet(pack, dir_ / "set", o));
  std::ofstream(dir_ / "file") << "x";
  ExpectError([&] { WriteSyntheticHomographySet(pack, dir_ / "file", o); }, "is not a folder");
  o.width = 100;
  ExpectError([&] { WriteSyntheticHomographySet(pack, dir_ / "y", o); }, "multiples of 16");
  o.width = 320;
  o.count = 0;
  ExpectError([&] { WriteSyntheticHomographySet(pack, dir_ / "y", o); }, "count must be > 0");
  ExpectError([] { ParseSyntheticPairKind("zoom"); }, "unknown pair kind 'zoom'");
}

}  // namespace
}  // namespace rcm
