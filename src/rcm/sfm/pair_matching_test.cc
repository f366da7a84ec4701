// rcm match --pairs as a library call: one file per pair with the plain
// matcher's matches, bad lines and unreadable images failing only their own
// pairs, resume keeping finished files, and folders that are never clobbered
// without being asked.
#include "rcm/sfm/pair_matching.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "rcm/io/image.h"
#include "rcm/matching/test_util.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

const fs::path kSamples = "/usr/share/doc/opencv-doc/examples/data";

class PairMatchingTest : public testing::TempDirTest {
 protected:
  void SetUp() override {
    TempDirTest::SetUp();
    if (!fs::exists(kSamples / "graf1.png")) GTEST_SKIP() << "opencv-doc samples not installed";
    fs::create_directories(dir_ / "images" / "sub");
    for (const char* name : {"graf1.png", "graf3.png", "box.png"}) {
      // Half size: the test is about the files, not the matching.
      cv::Mat image = ReadGrayImage((kSamples / name).string());
      cv::resize(image, image, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
      cv::imwrite(Dir(std::string("images/") + name), image);
    }
    fs::copy_file(Dir("images/box.png"), Dir("images/sub/box.png"));
    std::ofstream(Dir("images/broken.png")) << "not a png";
    options_.matcher.matcher.method = MatcherMethod::kOrb;
    options_.images = Dir("images");
    options_.output_dir = Dir("out");
  }
  void WritePairs(const std::string& text) { std::ofstream(Dir("pairs.txt")) << text; }
  PairMatchingResult Run() { return MatchPairsFile(Dir("pairs.txt"), options_); }
  std::string Out(const std::string& a, const std::string& b) const {
    return (fs::path(options_.output_dir) / PairMatchFileName(a, b, options_.extension)).string();
  }
  PairMatchingOptions options_;
};

TEST_F(PairMatchingTest, OneFilePerPairWithThePlainMatchersMatches) {
  WritePairs("# hloc pairs\ngraf1.png graf3.png\ngraf3.png box.png\nsub/box.png graf1.png\n");
  const PairMatchingResult r = Run();
  EXPECT_EQ(r.pairs, 3);
  EXPECT_EQ(r.matched, 3);
  EXPECT_EQ(r.failed, 0);
  EXPECT_EQ(r.stats.extractions, 4);  // each image once
  EXPECT_TRUE(fs::exists(Dir("out/run.json")));
  EXPECT_FALSE(fs::exists(Dir("out/failed.txt")));
  auto plain = CreateMatcher(options_.matcher.matcher);
  for (const auto& [a, b] : std::vector<std::pair<std::string, std::string>>{
           {"graf1.png", "graf3.png"}, {"graf3.png", "box.png"}, {"sub/box.png", "graf1.png"}}) {
    const MatchFile f = ReadMatches(Out(a, b));
    EXPECT_EQ(f.info.image0, a);
    EXPECT_EQ(f.info.image1, b);
    const cv::Mat i0 = ReadGrayImage(Dir("images/" + a)), i1 = ReadGrayImage(Dir("images/" + b));
    EXPECT_EQ(f.info.size0[0], i0.cols);
    EXPECT_EQ(f.info.size1[1], i1.rows);
    const Matches expected = plain->Match(i0, i1);
    EXPECT_GT(expected.size(), 0u) << a << " " << b;
    EXPECT_EQ(f.matches.size(), expected.size()) << a << " " << b;
    for (size_t k = 0; k < expected.size() && k < f.matches.size(); ++k) {
      ASSERT_EQ(f.matches.points0[k].x, expected.points0[k].x);
      ASSERT_EQ(f.matches.points1[k].y, expected.points1[k].y);
      ASSERT_EQ(f.matches.confidence[k], expected.confidence[k]);
    }
  }
  EXPECT_EQ(PairMatchFileName("sub/box.png", "graf1.png"), "sub_box.png__graf1.png.txt");
}

// Bad lines, a missing and an unreadable image, and a file-name collision
// each fail their own line, named; the good pairs are matched all the same.
TEST_F(PairMatchingTest, BadLinesAndImagesFailOnlyTheirPairs) {
  WritePairs(
      "graf1.png graf3.png\n"    // 1: fine
      "graf1.png\n"              // 2: one name
      "missing.png graf1.png\n"  // 3: no such image
      "broken.png graf3.png\n"   // 4: not an image
      "graf1.png graf3.png\n"    // 5: a duplicate, skipped
      "sub_box.png graf1.png\n"  // 6: a file name SafeFileName could give ...
      "sub/box.png graf1.png\n"  // 7: ... to this one too: a collision
      "box.png box.png\n");      // 8: with itself
  const PairMatchingResult r = Run();
  EXPECT_EQ(r.matched, 1);
  EXPECT_EQ(r.duplicates, 1);
  EXPECT_EQ(r.failed, 6);
  ASSERT_EQ(r.errors.size(), 6u);
  std::string all;
  for (const auto& e : r.errors) all += e + "\n";
  for (const char* part : {"line 2: expected two image names", "line 8: pairs image 'box.png'",
                           "line 3: missing.png graf1.png", "line 4: broken.png graf3.png",
                           "line 6: sub_box.png graf1.png", "line 7: its match file"}) {
    EXPECT_NE(all.find(part), std::string::npos) << part << " in\n" << all;
  }
  std::ifstream failed(Dir("out/failed.txt"));
  std::string text((std::istreambuf_iterator<char>(failed)), {});
  EXPECT_EQ(text, all);
  EXPECT_TRUE(fs::exists(Out("graf1.png", "graf3.png")));
  EXPECT_FALSE(fs::exists(Out("broken.png", "graf3.png")));
}

TEST_F(PairMatchingTest, ResumeKeepsFinishedFilesAndMatchesTheRest) {
  WritePairs("graf1.png graf3.png\ngraf3.png box.png\n");
  ASSERT_EQ(Run().matched, 2);
  // A run cut short: one file gone, one left half-written by an older tool.
  fs::remove(Out("graf3.png", "box.png"));
  const std::string kept = Out("graf1.png", "graf3.png");
  const auto before = fs::last_write_time(kept);
  WritePairs("graf1.png graf3.png\ngraf3.png box.png\ngraf1.png box.png\n");
  std::ofstream(Out("graf1.png", "box.png")) << "# columns: x0 y0 x1 y1 confidence\n1 2 3\n";
  // Without --resume or --overwrite the folder is not touched.
  testing::ExpectError([&] { Run(); }, "pass --resume");
  options_.resume = true;
  const PairMatchingResult r = Run();
  EXPECT_EQ(r.resumed, 1);
  EXPECT_EQ(r.matched, 2);  // the missing file and the broken one
  EXPECT_EQ(fs::last_write_time(kept), before);
  EXPECT_GT(ReadMatches(Out("graf1.png", "box.png")).matches.size(), 0u);
  // Everything done: a resumed run matches nothing and builds no matcher.
  const PairMatchingResult again = Run();
  EXPECT_EQ(again.resumed, 3);
  EXPECT_EQ(again.matched, 0);
  EXPECT_EQ(again.stats.extractions, 0);
}

TEST_F(PairMatchingTest, OtherSettingsAreNotResumedAndOverwriteStartsOver) {
  WritePairs("graf1.png graf3.png\n");
  ASSERT_EQ(Run().matched, 1);
  std::ofstream(Dir("out/notes.md")) << "mine";
  options_.resume = true;
  options_.matcher.matcher.max_fine_std = 0.5f;
  testing::ExpectError([&] { Run(); }, "its settings (run.json) differ");
  options_.matcher.matcher.max_fine_std.reset();
  options_.matcher.matcher.max_features = 100;
  testing::ExpectError([&] { Run(); }, "its settings (run.json) differ");
  options_.resume = false;
  options_.overwrite = true;
  const PairMatchingResult r = Run();
  EXPECT_EQ(r.matched, 1);
  EXPECT_LE(ReadMatches(Out("graf1.png", "graf3.png")).matches.size(), 100u);
  EXPECT_TRUE(fs::exists(Dir("out/notes.md")));  // not the run's: kept
  // A folder holding something that is not a run is never resumed into.
  fs::create_directories(Dir("other"));
  std::ofstream(Dir("other/x.txt")) << "x";
  options_.overwrite = false;
  options_.resume = true;
  options_.output_dir = Dir("other");
  testing::ExpectError([&] { Run(); }, "no run.json");
}

TEST_F(PairMatchingTest, BadOptionsAndInputsAreNamedBeforeMatching) {
  WritePairs("graf1.png graf3.png\n");
  options_.output_dir = Dir("images");
  testing::ExpectError([&] { Run(); }, "must not be the image folder");
  options_.output_dir = Dir("out");
  options_.extension = ".csv";
  testing::ExpectError([&] { Run(); }, "must be .txt or .json");
  options_.extension = ".json";
  testing::ExpectError([&] { MatchPairsFile(Dir("nope.txt"), options_); }, "nope.txt");
  options_.images = Dir("no_images");
  testing::ExpectError([&] { Run(); }, "no_images");
  options_.images = Dir("images");
  WritePairs("# nothing\n");
  testing::ExpectError([&] { Run(); }, "names no pairs");
  EXPECT_FALSE(fs::exists(Dir("out")));
  WritePairs("graf1.png graf3.png\n");
  EXPECT_EQ(Run().matched, 1);
  EXPECT_TRUE(ReadCompleteMatchFile(Out("graf1.png", "graf3.png")).has_value());
  EXPECT_FALSE(ReadCompleteMatchFile(Dir("out/absent.json")).has_value());
}

}  // namespace
}  // namespace rcm
