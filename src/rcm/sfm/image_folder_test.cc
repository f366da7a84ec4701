#include "rcm/sfm/image_folder.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

TEST(SfmImageFolder, FoundAsRecordedMovedTogetherAndMovedAlone) {
  const fs::path dir = testing::TempDir("sfm_image_folder");
  fs::create_directories(dir / "site" / "photos");
  fs::create_directories(dir / "site" / "out");
  WriteSfmImageFolder((dir / "site" / "out").string(), (dir / "site" / "photos").string());
  EXPECT_TRUE(fs::equivalent(FindSfmImageFolder((dir / "site" / "out").string()),
                             dir / "site" / "photos"));

  // Map and photos moved together: the relative path finds the new place.
  fs::rename(dir / "site", dir / "moved");
  EXPECT_TRUE(fs::equivalent(FindSfmImageFolder((dir / "moved" / "out").string()),
                             dir / "moved" / "photos"));

  // The map moved alone: the absolute path, when the photos are still there.
  fs::create_directories(dir / "site" / "photos");
  fs::create_directories(dir / "elsewhere");
  fs::rename(dir / "moved" / "out", dir / "elsewhere" / "out");
  const std::string found = FindSfmImageFolder((dir / "elsewhere" / "out").string());
  EXPECT_TRUE(fs::equivalent(found, dir / "site" / "photos")) << found;

  // Neither: an error naming both places and the flag.
  fs::remove_all(dir / "site");
  testing::ExpectError([&] { FindSfmImageFolder((dir / "elsewhere" / "out").string()); },
                       "pass --map-images DIR");
  fs::remove_all(dir);
}

TEST(SfmImageFolder, NoRecordIsEmptyAndABadRecordIsNamed) {
  const fs::path dir = testing::TempDir("sfm_image_folder_bad");
  EXPECT_EQ(FindSfmImageFolder(dir.string()), "");  // a COLMAP model made elsewhere
  std::ofstream(dir / kSfmImageFolderFile) << "{\"absolute\": 3";
  testing::ExpectError([&] { FindSfmImageFolder(dir.string()); }, "image_folder.json");
  std::ofstream(dir / kSfmImageFolderFile) << "{\"absolute\": \"/x\"}";
  testing::ExpectError([&] { FindSfmImageFolder(dir.string()); }, "has no 'relative' string");
  testing::ExpectError([&] { WriteSfmImageFolder((dir / "no" / "such").string(), dir.string()); },
                       "cannot write");
  fs::remove_all(dir);
}

}  // namespace
}  // namespace rcm
