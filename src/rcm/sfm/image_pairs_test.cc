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

// A malformed line is reported with its line number and the other lines are
// still read, in order, as written (no reordering, duplicates kept).
TEST(ImagePairs, ReadPairsFileKeepsGoodLinesAndNamesBadOnes) {
  const auto dir = testing::TempDir("read_pairs");
  const auto path = (dir / "pairs.txt").string();
  std::ofstream(path)
      << "# header\nb.png a.png\nonly.png\nc.png c.png\n\na b c\nx/y.jpg z.jpg # c\n"
      << "b.png a.png\n";
  const PairsFile f = ReadPairsFile(path);
  ASSERT_EQ(f.pairs.size(), 3u);
  EXPECT_EQ(f.pairs[0].name0, "b.png");
  EXPECT_EQ(f.pairs[0].name1, "a.png");
  EXPECT_EQ(f.pairs[0].line, 2);
  EXPECT_EQ(f.pairs[1].name0, "x/y.jpg");
  EXPECT_EQ(f.pairs[1].line, 7);
  EXPECT_EQ(f.pairs[2].line, 8);
  ASSERT_EQ(f.errors.size(), 3u);
  EXPECT_NE(f.errors[0].find("line 3: expected two image names"), std::string::npos);
  EXPECT_NE(f.errors[1].find("line 4: pairs image 'c.png' with itself"), std::string::npos);
  EXPECT_NE(f.errors[2].find("line 6: expected two image names"), std::string::npos);
  EXPECT_NE(f.errors[0].find(path), std::string::npos);
  testing::ExpectError([&] { ReadPairsFile((dir / "missing.txt").string()); }, "missing.txt");
}

TEST(ImageNumbering, NumbersNamesInOrderOfFirstMention) {
  ImageNumbering images;
  EXPECT_EQ(images.Add("b.png"), std::make_pair(0, true));
  EXPECT_EQ(images.Add("a.png"), std::make_pair(1, true));
  EXPECT_EQ(images.Add("b.png"), std::make_pair(0, false));
  EXPECT_EQ(images.names(), (std::vector<std::string>{"b.png", "a.png"}));
}

}  // namespace
}  // namespace rcm
