#include "rcm/matching/match_io.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <string>

#include "rcm/util/check.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

using testing::ErrorOf;

#define EXPECT_ERROR_HAS(call, text)                                              \
  do {                                                                            \
    const std::string message_ = ErrorOf([&] { (void)(call); });                  \
    EXPECT_FALSE(message_.empty()) << #call " did not throw rcm::Error";          \
    EXPECT_NE(message_.find(text), std::string::npos) << "message: " << message_; \
  } while (0)

Matches RandomMatches(std::size_t n, std::mt19937* rng) {
  std::uniform_real_distribution<float> coord(-0.5f, 1023.5f), unit(0.f, 1.f);
  Matches m;
  for (std::size_t i = 0; i < n; ++i) {
    m.points0.push_back({coord(*rng), coord(*rng)});
    m.points1.push_back({coord(*rng), coord(*rng)});
    m.confidence.push_back(unit(*rng));
  }
  for (std::size_t i = 0; i < n + 3; ++i) m.source_keypoints.push_back({coord(*rng), coord(*rng)});
  m.switched = true;
  m.switch_probability = 0.8125f;
  return m;
}

MatchFileInfo Info() {
  MatchFileInfo info;
  info.method = "sift";
  info.image0 = "images/a b/graf1.png";  // spaces survive (stored only, never opened)
  info.image1 = "graf3.png";
  info.size0 = {800, 640};
  info.size1 = {801, 641};
  return info;
}

void ExpectSamePoints(const Matches& a, const Matches& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a.points0[i].x, b.points0[i].x);
    EXPECT_EQ(a.points0[i].y, b.points0[i].y);
    EXPECT_EQ(a.points1[i].x, b.points1[i].x);
    EXPECT_EQ(a.points1[i].y, b.points1[i].y);
    EXPECT_EQ(a.confidence[i], b.confidence[i]);
  }
  EXPECT_EQ(a.switched, b.switched);
  EXPECT_EQ(a.switch_probability, b.switch_probability);
}

void ExpectSameInfo(const MatchFileInfo& a, const MatchFileInfo& b) {
  EXPECT_EQ(a.method, b.method);
  EXPECT_EQ(a.image0, b.image0);
  EXPECT_EQ(a.image1, b.image1);
  EXPECT_EQ(a.size0, b.size0);
  EXPECT_EQ(a.size1, b.size1);
}

void WriteText(const fs::path& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

class MatchIoTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = testing::TempDir("match_io"); }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
  std::mt19937 rng_{42};
};

TEST_F(MatchIoTest, TextRoundTripIsExact) {
  const Matches m = RandomMatches(500, &rng_);
  const std::string path = (dir_ / "m.txt").string();
  WriteMatches(path, m, Info());
  const MatchFile read = ReadMatches(path);
  ExpectSamePoints(read.matches, m);
  ExpectSameInfo(read.info, Info());
  EXPECT_TRUE(read.matches.source_keypoints.empty());  // not stored in text
}

TEST_F(MatchIoTest, JsonRoundTripIsExact) {
  const Matches m = RandomMatches(300, &rng_);
  const std::string path = (dir_ / "m.json").string();
  WriteMatches(path, m, Info());
  const MatchFile read = ReadMatches(path);
  ExpectSamePoints(read.matches, m);
  ExpectSameInfo(read.info, Info());
  ASSERT_EQ(read.matches.source_keypoints.size(), m.source_keypoints.size());
  for (std::size_t i = 0; i < m.source_keypoints.size(); ++i) {
    EXPECT_EQ(read.matches.source_keypoints[i].x, m.source_keypoints[i].x);
    EXPECT_EQ(read.matches.source_keypoints[i].y, m.source_keypoints[i].y);
  }
}

TEST_F(MatchIoTest, FormatMatchesGivesTheBytesWriteMatchesWrites) {
  const Matches m = RandomMatches(50, &rng_);
  for (const char* name : {"f.txt", "f.json"}) {
    const std::string path = (dir_ / name).string();
    WriteMatches(path, m, Info());
    std::ifstream in(path, std::ios::binary);
    const std::string written((std::istreambuf_iterator<char>(in)), {});
    EXPECT_EQ(FormatMatches(path, m, Info()), written) << name;
    EXPECT_FALSE(fs::exists(path + ".tmp")) << name;
  }
}

TEST_F(MatchIoTest, WriteFileWholeReplacesOrLeavesAlone) {
  const std::string path = (dir_ / "w.txt").string();
  WriteFileWhole(path, "first");
  WriteFileWhole(path, "second\n");
  std::ifstream in(path, std::ios::binary);
  EXPECT_EQ(std::string((std::istreambuf_iterator<char>(in)), {}), "second\n");
  EXPECT_ERROR_HAS(WriteFileWhole((dir_ / "none" / "w.txt").string(), "x"), "does not exist");
}

TEST_F(MatchIoTest, KeypointsRoundTripIsExact) {
  const Matches m = RandomMatches(200, &rng_);
  const std::string path = (dir_ / "k.txt").string();
  WriteFileWhole(path, FormatKeypoints(m.source_keypoints, "sub/a b.jpg"));
  const std::vector<Point2f> read = ReadKeypoints(path);
  ASSERT_EQ(read.size(), m.source_keypoints.size());
  for (std::size_t i = 0; i < read.size(); ++i) {
    EXPECT_EQ(read[i].x, m.source_keypoints[i].x);
    EXPECT_EQ(read[i].y, m.source_keypoints[i].y);
  }
  WriteFileWhole(path, FormatKeypoints({}, "empty.png"));
  EXPECT_TRUE(ReadKeypoints(path).empty());
}

TEST_F(MatchIoTest, BadKeypointFilesNameTheProblem) {
  const std::string path = (dir_ / "k.txt").string();
  std::string bytes = FormatKeypoints({{1.f, 2.f}, {3.f, 4.f}}, "a.png");
  WriteFileWhole(path, bytes.substr(0, bytes.size() - 2));  // the last row cut
  EXPECT_ERROR_HAS(ReadKeypoints(path), "line 6");
  WriteFileWhole(path, bytes.substr(0, bytes.find("3 4")));
  EXPECT_ERROR_HAS(ReadKeypoints(path), "declares num_keypoints: 2 but has 1");
  WriteFileWhole(path, "1 2\n");
  EXPECT_ERROR_HAS(ReadKeypoints(path), "no '# num_keypoints:' line");
  EXPECT_ERROR_HAS(ReadKeypoints((dir_ / "none.txt").string()), "keypoint file");
  EXPECT_ERROR_HAS(FormatKeypoints({{NAN, 1.f}}, "a.png"), "non-finite");
}

TEST_F(MatchIoTest, EmptyMatchesRoundTrip) {
  for (const char* name : {"e.txt", "e.json"}) {
    const std::string path = (dir_ / name).string();
    WriteMatches(path, Matches{}, MatchFileInfo{});
    const MatchFile read = ReadMatches(path);
    EXPECT_TRUE(read.matches.empty()) << name;
  }
}

TEST_F(MatchIoTest, TextIsPlainRowsWithCommentHeader) {
  Matches m;
  m.points0 = {{1.5f, 2.f}};
  m.points1 = {{3.25f, 4.f}};
  m.confidence = {0.5f};
  const fs::path path = dir_ / "one.txt";
  WriteMatches(path.string(), m, Info());
  std::ifstream in(path);
  std::string line, last;
  int rows = 0;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    last = line;
    ++rows;
  }
  EXPECT_EQ(rows, 1);
  EXPECT_EQ(last, "1.5 2 3.25 4 0.5");
}

TEST_F(MatchIoTest, ReadsBareRows) {
  const fs::path path = dir_ / "bare.txt";
  WriteText(path, "1 2 3 4 0.5\r\n\n  5.5\t6 7 8 1e-1\n");
  const MatchFile read = ReadMatches(path.string());
  ASSERT_EQ(read.matches.size(), 2u);
  EXPECT_EQ(read.matches.points1[1].x, 7.f);
  EXPECT_FLOAT_EQ(read.matches.confidence[1], 0.1f);
}

TEST_F(MatchIoTest, MalformedTextNamesFileAndLine) {
  const fs::path path = dir_ / "bad.txt";
  WriteText(path, "# method: sift\n1 2 3 4 0.5\n1 2 3 x 0.5\n");
  EXPECT_ERROR_HAS(ReadMatches(path.string()), path.string() + " line 3");
  WriteText(path, "1 2 3 4\n");
  EXPECT_ERROR_HAS(ReadMatches(path.string()), "got 4");
}

TEST_F(MatchIoTest, TruncatedTextIsDetected) {
  const fs::path path = dir_ / "cut.txt";
  WriteText(path, "# num_matches: 3\n1 2 3 4 0.5\n");
  EXPECT_ERROR_HAS(ReadMatches(path.string()), "num_matches: 3 but has 1");
}

TEST_F(MatchIoTest, MalformedJsonNamesFileAndKey) {
  const fs::path path = dir_ / "bad.json";
  WriteText(path, "{\"matches\": [[1, 2, 3, 4, 0.5], [1, 2, 3]]}");
  EXPECT_ERROR_HAS(ReadMatches(path.string()), "\"matches\"[1] must be an array of 5");
  WriteText(path, "{\"method\": \"sift\"}");
  EXPECT_ERROR_HAS(ReadMatches(path.string()), "no key \"matches\"");
  WriteText(path, "{\"matches\": [[1, 2, 3, 4, 0.5]], \"num_matches\": 2}");
  EXPECT_ERROR_HAS(ReadMatches(path.string()), "\"num_matches\" is 2");
  WriteText(path, "{\"matches\": [[1, 2, 3, 4, 0.5]");
  EXPECT_ERROR_HAS(ReadMatches(path.string()), path.string() + " is not valid JSON");
  WriteText(path, "{\"matches\": [], \"size0\": [1]}");
  EXPECT_ERROR_HAS(ReadMatches(path.string()), "\"size0\" must be [width, height]");
}

TEST_F(MatchIoTest, MissingFileNamesThePath) {
  const std::string path = (dir_ / "none.json").string();
  EXPECT_ERROR_HAS(ReadMatches(path), path + " does not exist");
  EXPECT_ERROR_HAS(ReadMatches((dir_ / "none.txt").string()), "does not exist");
}

TEST_F(MatchIoTest, WriteErrors) {
  Matches m;
  const std::string no_folder = (dir_ / "missing" / "m.txt").string();
  EXPECT_ERROR_HAS(WriteMatches(no_folder, m, Info()), "missing does not exist");
  m.points0 = {{1.f, 2.f}};
  EXPECT_ERROR_HAS(WriteMatches((dir_ / "m.txt").string(), m, Info()), "0 points1");
  m.points1 = {{1.f, 2.f}};
  m.confidence = {std::nanf("")};
  EXPECT_ERROR_HAS(WriteMatches((dir_ / "m.json").string(), m, Info()), "non-finite");
}

TEST_F(MatchIoTest, OverwritesAnExistingOutput) {
  const std::string path = (dir_ / "m.txt").string();
  WriteMatches(path, RandomMatches(10, &rng_), Info());
  WriteMatches(path, RandomMatches(3, &rng_), Info());
  EXPECT_EQ(ReadMatches(path).matches.size(), 3u);
}

TEST_F(MatchIoTest, RefusesToOverwriteAnInput) {
  const fs::path image = dir_ / "a.png";
  WriteText(image, "x");
  fs::create_directories(dir_ / "sub");
  const std::string same_via_dots = (dir_ / "sub" / ".." / "a.png").string();
  EXPECT_ERROR_HAS(CheckOutputIsNotInput(same_via_dots, {"other.png", image.string()}, "--output"),
                   "refusing to write --output");
  fs::create_symlink(image, dir_ / "link.png");
  EXPECT_ERROR_HAS(CheckOutputIsNotInput((dir_ / "link.png").string(), {image.string()}, "--viz"),
                   "it is the input image");
  fs::create_hard_link(image, dir_ / "hard.png");
  EXPECT_ERROR_HAS(CheckOutputIsNotInput((dir_ / "hard.png").string(), {image.string()}, "--viz"),
                   "it is the input image");
  EXPECT_NO_THROW(CheckOutputIsNotInput((dir_ / "out.txt").string(), {image.string()}, "--output"));
  EXPECT_NO_THROW(
      CheckOutputIsNotInput((dir_ / "new" / "out.txt").string(), {image.string()}, "--output"));
}

}  // namespace
}  // namespace rcm
