#include "rcm/io/image.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "rcm/util/check.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

const fs::path kSamples = "/usr/share/doc/opencv-doc/examples/data";

using testing::ErrorOf;

#define EXPECT_ERROR_HAS(call, text)                                              \
  do {                                                                            \
    const std::string message_ = ErrorOf([&] { (void)(call); });                  \
    EXPECT_FALSE(message_.empty()) << #call " did not throw rcm::Error";          \
    EXPECT_NE(message_.find(text), std::string::npos) << "message: " << message_; \
  } while (0)

cv::Mat Pattern(int rows, int cols, int type) {
  cv::Mat m(rows, cols, type);
  cv::randu(m, 0, type == CV_16UC1 ? 65535 : 255);
  return m;
}

std::vector<char> Bytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<char>(std::istreambuf_iterator<char>(in), {});
}

void WriteBytes(const fs::path& path, const std::vector<char>& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

class ImageTest : public ::testing::Test {
 protected:
  void SetUp() override {
    cv::theRNG().state = 12345;
    dir_ = testing::TempDir("image");
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST_F(ImageTest, PngRoundTripIsExact) {
  const cv::Mat gray = Pattern(37, 53, CV_8UC1);
  const std::string path = (dir_ / "gray.png").string();
  WriteImage(path, gray);
  const cv::Mat read = ReadGrayImage(path);
  ASSERT_EQ(read.type(), CV_8UC1);
  ASSERT_EQ(read.size(), gray.size());
  EXPECT_EQ(cv::norm(read, gray, cv::NORM_INF), 0.0);

  const cv::Mat color = ReadColorImage(path);
  ASSERT_EQ(color.type(), CV_8UC3);
  std::vector<cv::Mat> channels;
  cv::split(color, channels);
  for (const cv::Mat& c : channels) EXPECT_EQ(cv::norm(c, gray, cv::NORM_INF), 0.0);
}

TEST_F(ImageTest, ReadsColourFilesAsGray) {
  const cv::Mat bgr = Pattern(20, 30, CV_8UC3);
  const std::string path = (dir_ / "color.png").string();
  WriteImage(path, bgr);
  const cv::Mat gray = ReadGrayImage(path);
  ASSERT_EQ(gray.type(), CV_8UC1);
  EXPECT_LE(cv::norm(gray, ToGray(bgr), cv::NORM_INF), 1.0);
}

TEST_F(ImageTest, ReadsSampleImage) {
  if (!fs::exists(kSamples / "graf1.png")) GTEST_SKIP() << "opencv-doc samples not installed";
  const cv::Mat image = ReadGrayImage((kSamples / "graf1.png").string());
  EXPECT_EQ(image.type(), CV_8UC1);
  EXPECT_EQ(image.cols, 800);
  EXPECT_EQ(image.rows, 640);
}

TEST_F(ImageTest, MissingFileNamesThePath) {
  const std::string path = (dir_ / "nope.png").string();
  EXPECT_ERROR_HAS(ReadGrayImage(path), path + " does not exist");
  EXPECT_ERROR_HAS(ReadColorImage(path), path);
}

TEST_F(ImageTest, FolderIsNotAnImage) {
  EXPECT_ERROR_HAS(ReadGrayImage(dir_.string()), "not a regular file");
}

TEST_F(ImageTest, EmptyFileNamesThePath) {
  const fs::path path = dir_ / "empty.png";
  WriteBytes(path, {});
  EXPECT_ERROR_HAS(ReadGrayImage(path.string()), path.string() + " is empty");
}

TEST_F(ImageTest, GarbageIsCorrupt) {
  const fs::path path = dir_ / "garbage.png";
  WriteBytes(path, {'n', 'o', 't', ' ', 'a', 'n', ' ', 'i', 'm', 'a', 'g', 'e'});
  EXPECT_ERROR_HAS(ReadGrayImage(path.string()), path.string() + " is corrupt");
}

TEST_F(ImageTest, TruncatedPngIsRefused) {
  const fs::path full = dir_ / "full.png";
  WriteImage(full.string(), Pattern(64, 64, CV_8UC1));
  std::vector<char> bytes = Bytes(full);
  for (std::size_t keep : {bytes.size() / 2, bytes.size() - 1, std::size_t{12}}) {
    const fs::path cut = dir_ / ("cut" + std::to_string(keep) + ".png");
    WriteBytes(cut, std::vector<char>(bytes.begin(), bytes.begin() + keep));
    EXPECT_ERROR_HAS(ReadGrayImage(cut.string()), cut.string() + " is a truncated PNG");
  }
}

TEST_F(ImageTest, TruncatedJpegIsRefused) {
  const fs::path full = dir_ / "full.jpg";
  WriteImage(full.string(), Pattern(64, 64, CV_8UC3));
  EXPECT_EQ(ReadGrayImage(full.string()).size(), cv::Size(64, 64));
  std::vector<char> bytes = Bytes(full);
  for (std::size_t keep : {bytes.size() / 2, bytes.size() - 2, std::size_t{100}}) {
    const fs::path cut = dir_ / ("cut" + std::to_string(keep) + ".jpg");
    WriteBytes(cut, std::vector<char>(bytes.begin(), bytes.begin() + keep));
    EXPECT_ERROR_HAS(ReadGrayImage(cut.string()), cut.string() + " is a truncated JPEG");
  }
}

// A 46-byte PNG that claims 100000 × 100000 pixels (a decompression bomb's
// header) is refused from its header, with rcm's message, not decoded.
TEST_F(ImageTest, HugeDimensionsAreRefusedBeforeDecoding) {
  std::vector<char> png = {'\x89', 'P', 'N', 'G', '\r', '\n', '\x1a', '\n',
                           0, 0, 0, 13, 'I', 'H', 'D', 'R',
                           0, 1, static_cast<char>(0x86), static_cast<char>(0xA0),  // width 100000
                           0, 1, static_cast<char>(0x86), static_cast<char>(0xA0),  // height 100000
                           8, 0, 0, 0, 0, 0, 0, 0, 0};
  for (char c : std::vector<char>{0, 0, 0, 0, 'I', 'E', 'N', 'D', 0, 0, 0, 0}) png.push_back(c);
  const fs::path bomb = dir_ / "bomb.png";
  WriteBytes(bomb, png);
  EXPECT_EQ(ReadImageSize(bomb.string()), cv::Size(100000, 100000));
  EXPECT_ERROR_HAS(ReadGrayImage(bomb.string()), "is 100000x100000 (10000000000 pixels), more than the limit");
  // The limit is the caller's: a real image above a small limit is refused too.
  const fs::path small = dir_ / "small.png";
  cv::imwrite(small.string(), Pattern(40, 50, CV_8UC1));
  EXPECT_EQ(ReadImageSize(small.string()), cv::Size(50, 40));
  EXPECT_ERROR_HAS(ReadGrayImage(small.string(), 1000), "is 50x40 (2000 pixels), more than the limit of 1000");
  EXPECT_EQ(ReadGrayImage(small.string(), 2000).size(), cv::Size(50, 40));
  // Header sizes of the other formats match what OpenCV decodes.
  for (const char* ext : {".jpg", ".bmp", ".pgm", ".webp", ".tif"}) {
    const fs::path f = dir_ / (std::string("p") + ext);
    cv::imwrite(f.string(), Pattern(37, 61, CV_8UC1));
    EXPECT_EQ(ReadImageSize(f.string()), cv::Size(61, 37)) << ext;
  }
}

TEST_F(ImageTest, ToGrayConvertsChannelsAndDepths) {
  const cv::Mat gray = Pattern(8, 9, CV_8UC1);
  const cv::Mat same = ToGray(gray);
  EXPECT_EQ(same.data, gray.data);  // no copy

  cv::Mat bgr, bgra;
  cv::merge(std::vector<cv::Mat>{gray, gray, gray}, bgr);
  cv::merge(std::vector<cv::Mat>{gray, gray, gray, gray}, bgra);
  EXPECT_EQ(cv::norm(ToGray(bgr), gray, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(ToGray(bgra), gray, cv::NORM_INF), 0.0);

  cv::Mat gray16;
  gray.convertTo(gray16, CV_16U, 257.0);
  const cv::Mat back = ToGray(gray16);
  ASSERT_EQ(back.type(), CV_8UC1);
  EXPECT_EQ(cv::norm(back, gray, cv::NORM_INF), 0.0);

  EXPECT_EQ(ToBgr(gray).type(), CV_8UC3);
  EXPECT_EQ(ToBgr(bgra).type(), CV_8UC3);
}

TEST_F(ImageTest, ToGrayRefusesBadInput) {
  EXPECT_ERROR_HAS(ToGray(cv::Mat()), "empty");
  EXPECT_ERROR_HAS(ToGray(cv::Mat(4, 4, CV_8UC2, cv::Scalar(0))), "got 2");
  EXPECT_ERROR_HAS(ToGray(cv::Mat(4, 4, CV_32FC1, cv::Scalar(0))), "8-bit or 16-bit");
}

TEST_F(ImageTest, WriteImageErrorsNameThePath) {
  const cv::Mat image = Pattern(4, 4, CV_8UC1);
  const std::string no_folder = (dir_ / "missing" / "x.png").string();
  EXPECT_ERROR_HAS(WriteImage(no_folder, image), "missing does not exist");
  EXPECT_ERROR_HAS(WriteImage((dir_ / "x.bmpx").string(), image), ".png, .jpg or .jpeg");
  EXPECT_ERROR_HAS(WriteImage((dir_ / "x.png").string(), cv::Mat()), "empty");
}

}  // namespace
}  // namespace rcm
