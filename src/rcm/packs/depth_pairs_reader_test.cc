#include "rcm/packs/depth_pairs_reader.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <string>

#include "rcm/io/safetensors.h"
#include "rcm/train/depth_pairs.h"
#include "rcm/util/check.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

using testing::ExpectError;

namespace fs = std::filesystem;

const char* kCameras =
    " 100 0 39.5 0 100 29.5 0 0 1"
    " 110 0 40 0 110 30 0 0 1"
    " 1 0 0 0.1 0 1 0 0 0 0 1 0.05 0 0 0 1";

void WriteImage(const fs::path& path, int width, int height) {
  cv::Mat m(height, width, CV_8UC1);
  cv::randu(m, 0, 255);
  ASSERT_TRUE(cv::imwrite(path.string(), m));
}

TEST(DepthPairsReader, ReadsPngAndSafetensorsDepth) {
  const auto dir = testing::TempDir("depth_reader");
  fs::create_directories(dir / "scene");
  WriteImage(dir / "scene" / "a.png", 80, 60);
  WriteImage(dir / "scene" / "b.jpg", 80, 60);
  auto depth0 = torch::rand({60, 80}) * 10;
  depth0.index_put_({0, 0}, 0.0f);  // invalid
  WriteDepthPng((dir / "scene" / "a_depth.png").string(), depth0);
  const auto depth1 = torch::rand({60, 80}) * 5 + 1;
  WriteSafetensors((dir / "scene" / "b_depth.safetensors").string(), {{"depth", depth1}});
  const auto index = dir / "pairs.txt";
  std::ofstream(index) << "# MegaDepth-style pairs\n\n"
                       << "scene/a.png scene/b.jpg scene/a_depth.png scene/b_depth.safetensors"
                       << kCameras << "  # a comment\n";
  const DepthPairSet set = ReadDepthPairsIndex(index.string());
  ASSERT_EQ(set.size(), 1);
  const DepthPairRecord& r = set.pairs[0];
  EXPECT_EQ(r.name, "scene/a.png scene/b.jpg");
  EXPECT_EQ(r.image0.sizes(), torch::IntArrayRef({60, 80}));
  EXPECT_LT((r.depth0 - depth0).abs().max().item<float>(), 0.0006f);  // millimetres
  EXPECT_EQ(r.depth0[0][0].item<float>(), 0.0f);
  EXPECT_TRUE(torch::allclose(r.depth1, depth1));
  EXPECT_DOUBLE_EQ(r.K1[0][2].item<double>(), 40.0);
  EXPECT_DOUBLE_EQ(r.T_0to1[0][3].item<double>(), 0.1);
  EXPECT_DOUBLE_EQ(r.T_0to1[2][3].item<double>(), 0.05);
  ASSERT_EQ(r.files.size(), 4u);

  // Shrunk for the pack: long side 40, K halved about pixel centres.
  DepthIndexOptions small;
  small.max_side = 40;
  const DepthPairSet s = ReadDepthPairsIndex(index.string(), small);
  EXPECT_EQ(s.pairs[0].image0.sizes(), torch::IntArrayRef({30, 40}));
  EXPECT_EQ(s.pairs[0].depth1.sizes(), torch::IntArrayRef({30, 40}));
  EXPECT_NEAR(s.pairs[0].K0[0][2].item<double>(), 19.5, 1e-12);
  EXPECT_NEAR(s.pairs[0].K0[0][0].item<double>(), 50.0, 1e-12);

  // Round trip through a depth pack.
  const std::string pack = (dir / "depth.pack.safetensors").string();
  WriteDepthPack(pack, set);
  const DepthPairSet read = ReadDepthPack(pack);
  EXPECT_TRUE(torch::equal(read.pairs[0].depth0, r.depth0));
  fs::remove_all(dir);
}

TEST(DepthPairsReader, Errors) {
  const auto dir = testing::TempDir("depth_reader_errors");
  WriteImage(dir / "a.png", 80, 60);
  WriteImage(dir / "b.png", 80, 60);
  WriteDepthPng((dir / "d0.png").string(), torch::ones({60, 80}));
  WriteDepthPng((dir / "small.png").string(), torch::ones({30, 40}));
  cv::Mat eight(60, 80, CV_8UC1, cv::Scalar(3));
  cv::imwrite((dir / "eight.png").string(), eight);
  auto index = [&](const std::string& line) {
    const auto p = dir / "pairs.txt";
    std::ofstream(p) << line << "\n";
    return p.string();
  };
  ExpectError([&] { ReadDepthPairsIndex(index(std::string("a.png b.png d0.png small.png") + kCameras)); },
              "small.png is 40x30 but image " + (dir / "b.png").string() + " is 80x60");
  ExpectError([&] { ReadDepthPairsIndex(index(std::string("a.png b.png d0.png eight.png") + kCameras)); },
              "must be a single-channel 16-bit PNG");
  ExpectError([&] { ReadDepthPairsIndex(index("a.png b.png d0.png d0.png 1 2 3")); },
              "pairs.txt:1: expected 38 fields");
  ExpectError([&] { ReadDepthPairsIndex(index(std::string("a.png b.png d0.png nope.png") + kCameras)); },
              "nope.png does not exist");
  std::string bad = std::string("a.png b.png d0.png d0.png") + kCameras;
  bad.replace(bad.find("39.5"), 4, "x9.5");
  ExpectError([&] { ReadDepthPairsIndex(index(bad)); }, "('x9.5') is not a number");
  ExpectError([&] { ReadDepthPairsIndex(index("# nothing")); }, "lists no pair");
  ExpectError([&] { ReadDepthPairsIndex((dir / "missing.txt").string()); }, "cannot open");
  ExpectError([&] { ReadDepthMap((dir / "a.jpg").string()); }, "does not exist");
  fs::remove_all(dir);
}

}  // namespace
}  // namespace rcm
