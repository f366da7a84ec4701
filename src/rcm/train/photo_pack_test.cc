#include "rcm/train/photo_pack.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "rcm/io/safetensors.h"
#include "rcm/util/check.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

using testing::ExpectError;

namespace fs = std::filesystem;

PhotoPack SmallPack() {
  PhotoPack pack;
  pack.val_fraction = 0.25;
  pack.seed = 7;
  pack.max_side = 64;
  for (int i = 0; i < 6; ++i) {
    PackedPhoto p;
    p.name = "sub/photo_" + std::to_string(i) + ".png";
    p.folder = "photos/folder";  // stored only, never opened
    p.split = i % 3 == 0 ? PhotoSplit::kVal : PhotoSplit::kTrain;
    p.pixels = torch::randint(0, 256, {10 + i, 20 - i}, torch::kUInt8);
    pack.photos.push_back(p);
  }
  return pack;
}

TEST(PhotoPack, WriteReadRoundTrip) {
  torch::manual_seed(0);
  const auto dir = testing::TempDir("photo_pack_roundtrip");
  const std::string path = (dir / "train.pack.safetensors").string();
  const PhotoPack pack = SmallPack();
  WritePhotoPack(path, pack);
  const PhotoPack read = ReadPhotoPack(path);
  ASSERT_EQ(read.size(), pack.size());
  EXPECT_EQ(read.source, path);
  EXPECT_DOUBLE_EQ(read.val_fraction, 0.25);
  EXPECT_EQ(read.seed, 7u);
  EXPECT_EQ(read.max_side, 64);
  for (int64_t i = 0; i < pack.size(); ++i) {
    EXPECT_EQ(read.photos[i].name, pack.photos[i].name);
    EXPECT_EQ(read.photos[i].folder, pack.photos[i].folder);
    EXPECT_EQ(read.photos[i].split, pack.photos[i].split);
    EXPECT_TRUE(torch::equal(read.photos[i].pixels, pack.photos[i].pixels)) << i;
  }
  EXPECT_EQ(read.PixelBytes(), pack.PixelBytes());
  const PhotoPack val = read.Split(PhotoSplit::kVal), train = read.Split(PhotoSplit::kTrain);
  ASSERT_EQ(val.size(), 2);
  EXPECT_EQ(train.size(), 4);
  EXPECT_EQ(val.photos[1].name, "sub/photo_3.png");
  EXPECT_EQ(train.photos[0].name, "sub/photo_1.png");
  fs::remove_all(dir);
}

TEST(PhotoPack, SplitIsStableAndSeeded) {
  int val = 0;
  int differs = 0;
  const int n = 4000;
  for (int i = 0; i < n; ++i) {
    const std::string name = "bsds/" + std::to_string(i) + ".jpg";
    const PhotoSplit a = SplitForName(name, 0.1, 0);
    EXPECT_EQ(a, SplitForName(name, 0.1, 0));  // a function of the name alone
    val += a == PhotoSplit::kVal;
    differs += a != SplitForName(name, 0.1, 1);
  }
  EXPECT_NEAR(val / static_cast<double>(n), 0.1, 0.02);
  EXPECT_GT(differs, n / 20);  // another seed, another split
  EXPECT_EQ(SplitForName("x", 0.0, 3), PhotoSplit::kTrain);
  EXPECT_EQ(SplitForName("x", 1.0, 3), PhotoSplit::kVal);
  ExpectError([] { SplitForName("x", 1.5, 0); }, "val_fraction");
}

TEST(PhotoPack, Errors) {
  const auto dir = testing::TempDir("photo_pack_errors");
  const std::string path = (dir / "p.safetensors").string();
  ExpectError([&] { ReadPhotoPack((dir / "missing.safetensors").string()); }, "missing");
  ExpectError([&] { WritePhotoPack(path, PhotoPack{}); }, "empty photo pack");
  EXPECT_FALSE(fs::exists(path));

  PhotoPack bad = SmallPack();
  bad.photos[2].pixels = torch::zeros({4, 4}, torch::kFloat);
  ExpectError([&] { WritePhotoPack(path, bad); }, "photo sub/photo_2.png");

  // A safetensors file that is not a pack.
  WriteSafetensors(path, {{"x", torch::zeros({2})}});
  ExpectError([&] { ReadPhotoPack(path); }, "is not an rcm photo pack");

  // Another version.
  WritePhotoPack(path, SmallPack());
  auto file = ReadSafetensors(path);
  file.metadata["version"] = "99";
  WriteSafetensors(path, file.tensors, file.metadata);
  ExpectError([&] { ReadPhotoPack(path); }, "has version 99");

  // Metadata that disagrees with the tensors.
  file.metadata["version"] = std::to_string(kPhotoPackVersion);
  file.tensors.erase("photo.3");
  WriteSafetensors(path, file.tensors, file.metadata);
  ExpectError([&] { ReadPhotoPack(path); }, "holds 5 tensors but its metadata names 6");
  fs::remove_all(dir);
}

}  // namespace
}  // namespace rcm
