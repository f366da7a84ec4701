#include "rcm/sfm/image_pairs.h"

#include <gtest/gtest.h>

#include <fstream>

#include "rcm/util/testing.h"

namespace rcm {
namespace {

const std::vector<std::string> kNames = {"a.png", "b.png", "c.png", "d.png"};

TEST(ImagePairs, ExhaustiveAndSequential) {
  EXPECT_EQ(SelectImagePairs(kNames, "exhaustive").size(), 6u);
  const auto seq = SelectImagePairs(kNames, "sequential:2");
  EXPECT_EQ(seq, (std::vector<ImagePair>{{0, 1}, {0, 2}, {1, 2}, {1, 3}, {2, 3}}));
  EXPECT_EQ(SelectImagePairs(kNames, "sequential:9").size(), 6u);
  testing::ExpectError([] { SelectImagePairs(kNames, "sequential:0"); }, "sequential takes");
  testing::ExpectError([] { SelectImagePairs(kNames, "sequential:x"); }, "sequential takes");
  testing::ExpectError([] { SelectImagePairs(kNames, "nearest"); },
                       "neither exhaustive, sequential:K nor an existing pairs file");
}

TEST(ImagePairs, PairsFile) {
  const auto dir = testing::TempDir("image_pairs");
  const auto path = (dir / "pairs.txt").string();
  std::ofstream(path) << "# hloc pairs\nb.png a.png\n\nc.png d.png  # a comment\na.png b.png\n";
  EXPECT_EQ(SelectImagePairs(kNames, path), (std::vector<ImagePair>{{0, 1}, {2, 3}}));
  std::ofstream(path) << "a.png e.png\n";
  testing::ExpectError([&] { SelectImagePairs(kNames, path); },
                       "line 1: image 'e.png' is not among the images");
  std::ofstream(path) << "a.png\n";
  testing::ExpectError([&] { SelectImagePairs(kNames, path); }, "line 1: expected two image names");
  std::ofstream(path) << "a.png a.png\n";
  testing::ExpectError([&] { SelectImagePairs(kNames, path); }, "with itself");
  std::ofstream(path) << "# nothing\n";
  testing::ExpectError([&] { SelectImagePairs(kNames, path); }, "names no pairs");
}

}  // namespace
}  // namespace rcm
