#include "rcm/io/photo_folder.h"
#include "rcm/packs/photo_folder_pack.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <string>

#include "rcm/train/photo_pack.h"
#include "rcm/util/check.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

using testing::ExpectError;

namespace fs = std::filesystem;

void WritePhoto(const fs::path& path, int width, int height, int type) {
  fs::create_directories(path.parent_path());
  cv::Mat m(height, width, type);
  cv::randu(m, cv::Scalar::all(0), cv::Scalar::all(255));
  ASSERT_TRUE(cv::imwrite(path.string(), m)) << path;
}

void WriteText(const fs::path& path, const std::string& text) {
  std::ofstream(path) << text;
}

TEST(PhotoFolder, PacksFoldersRecursivelySortedGreyAndShrunk) {
  const auto dir = testing::TempDir("photo_folder_pack");
  WritePhoto(dir / "a" / "b.png", 300, 200, CV_8UC3);
  WritePhoto(dir / "a" / "sub" / "c.jpg", 100, 80, CV_8UC1);
  WritePhoto(dir / "a" / "A.PPM", 64, 120, CV_8UC3);
  WriteText(dir / "a" / "notes.txt", "not a photo");
  WriteText(dir / "a" / "broken.png", "not a png");
  WritePhoto(dir / "b" / "x.bmp", 50, 40, CV_8UC1);
  EXPECT_EQ(ListPhotoFiles((dir / "a").string()),
            (std::vector<std::string>{"A.PPM", "b.png", "broken.png", "sub/c.jpg"}));

  PackPhotosOptions options;
  options.max_side = 96;
  options.val_fraction = 0.5;
  const std::string out = (dir / "train.pack.safetensors").string();
  std::ostringstream log;
  const PackSummary s =
      PackPhotoFolders({(dir / "a").string(), (dir / "b").string()}, out, options, &log);
  EXPECT_EQ(s.photos, 4);
  EXPECT_EQ(s.skipped, 1);
  EXPECT_EQ(s.resized, 3);
  EXPECT_EQ(s.train + s.val, 4);
  ASSERT_EQ(s.warnings.size(), 1u);
  EXPECT_NE(s.warnings[0].find("broken.png"), std::string::npos);
  EXPECT_NE(log.str().find("warning: skipped unreadable photo"), std::string::npos);
  EXPECT_EQ(s.file_bytes, static_cast<int64_t>(fs::file_size(out)));

  const PhotoPack pack = ReadPhotoPack(out);
  ASSERT_EQ(pack.size(), 4);
  EXPECT_EQ(pack.photos[0].name, "A.PPM");
  EXPECT_EQ(pack.photos[1].name, "b.png");
  EXPECT_EQ(pack.photos[2].name, "sub/c.jpg");
  EXPECT_EQ(pack.photos[3].name, "x.bmp");
  EXPECT_EQ(pack.photos[3].folder, (dir / "b").string());
  EXPECT_EQ(pack.photos[0].pixels.sizes(), torch::IntArrayRef({96, 51}));  // 120x64 → 96x51
  EXPECT_EQ(pack.photos[1].pixels.sizes(), torch::IntArrayRef({64, 96}));
  EXPECT_EQ(pack.photos[3].pixels.sizes(), torch::IntArrayRef({40, 50}));  // small: kept
  EXPECT_EQ(pack.max_side, 96);
  for (const auto& p : pack.photos) {
    EXPECT_EQ(p.split, SplitForName(p.name, 0.5, 0)) << p.name;
  }

  // The output exists: refused without --force, replaced with it.
  ExpectError([&] { PackPhotoFolders({(dir / "b").string()}, out, options); },
              "exists; pass --force");
  options.force = true;
  EXPECT_EQ(PackPhotoFolders({(dir / "b").string()}, out, options).photos, 1);
  // Never over an input photo, even with --force.
  const auto input = dir / "b" / "x.bmp";
  const auto before = fs::file_size(input);
  ExpectError([&] { PackPhotoFolders({(dir / "b").string()}, input.string(), options); },
              "refusing to write the pack over input photo");
  EXPECT_EQ(fs::file_size(input), before);
  fs::remove_all(dir);
}

TEST(PhotoFolder, LinkedPhotosKeepTheirNamesInTheFolder) {
  // A folder of symbolic links (how one picks a subset of a scene's views):
  // the names are the links', not their targets' paths.
  const auto dir = testing::TempDir("photo_folder_links");
  WritePhoto(dir / "elsewhere" / "deep" / "x.png", 32, 24, CV_8UC1);
  fs::create_directories(dir / "views" / "sub");
  fs::create_symlink(dir / "elsewhere" / "deep" / "x.png", dir / "views" / "a.png");
  fs::create_symlink(dir / "elsewhere" / "deep" / "x.png", dir / "views" / "sub" / "b.png");
  EXPECT_EQ(ListPhotoFiles((dir / "views").string()),
            (std::vector<std::string>{"a.png", "sub/b.png"}));
  EXPECT_EQ(ListPhotoFiles((dir / "views/").string()),
            (std::vector<std::string>{"a.png", "sub/b.png"}));
  fs::remove_all(dir);
}

TEST(PhotoFolder, FolderErrors) {
  const auto dir = testing::TempDir("photo_folder_errors");
  const std::string out = (dir / "out.safetensors").string();
  ExpectError([&] { PackPhotoFolders({(dir / "missing").string()}, out, {}); },
              "missing does not exist");
  fs::create_directories(dir / "empty");
  WriteText(dir / "empty" / "readme.txt", "x");
  ExpectError([&] { PackPhotoFolders({(dir / "empty").string()}, out, {}); },
              "empty holds no photo");
  fs::create_directories(dir / "bad");
  WriteText(dir / "bad" / "1.jpg", "garbage");
  WriteText(dir / "bad" / "2.png", "");
  ExpectError([&] { PackPhotoFolders({(dir / "bad").string()}, out, {}); },
              "bad has no readable photo (2 files failed");
  WritePhoto(dir / "good" / "1.png", 40, 30, CV_8UC1);
  // A bad folder among good ones fails too, and nothing is written.
  ExpectError(
      [&] { PackPhotoFolders({(dir / "good").string(), (dir / "missing").string()}, out, {}); },
      "does not exist");
  EXPECT_FALSE(fs::exists(out));
  ExpectError([&] { PackPhotoFolders({(dir / "good").string()}, (dir / "nowhere" / "x").string(), {}); },
              "does not exist");
  PackPhotosOptions bad;
  bad.val_fraction = 1.0;
  ExpectError([&] { PackPhotoFolders({(dir / "good").string()}, out, bad); }, "--val-fraction");
  fs::remove_all(dir);
}

// The shared training photos fit in about 40 MB at the default max_side.
TEST(PhotoFolder, SharedTrainPhotosFitTheBudget) {
  RCM_REQUIRE_SHARED_DIR();
  const fs::path photos = testing::SharedDir() / "data" / "train_photos";
  if (!fs::exists(photos)) GTEST_SKIP() << photos << " is missing";
  const auto dir = testing::TempDir("photo_folder_shared");
  const std::string out = (dir / "train.pack.safetensors").string();
  const PackSummary s = PackPhotoFolders({photos.string()}, out, PackPhotosOptions{});
  EXPECT_EQ(s.photos, 704);
  EXPECT_EQ(s.skipped, 0);
  EXPECT_LE(s.file_bytes, 40'000'000);
  EXPECT_NEAR(s.val / 704.0, 0.1, 0.03);
  std::cout << "train_photos pack: " << s.file_bytes << " bytes, " << s.train << " train, "
            << s.val << " val\n";
  fs::remove_all(dir);
}

}  // namespace
}  // namespace rcm
