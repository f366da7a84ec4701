#include "rcm/io/image.h"

#include <algorithm>
#include <cctype>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "rcm/util/check.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

std::vector<std::uint8_t> ReadBytes(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) RCM_THROW("image file ", path, " does not exist");
  if (!fs::is_regular_file(path, ec)) RCM_THROW("image path ", path, " is not a regular file");
  const auto size = fs::file_size(path, ec);
  if (ec) RCM_THROW("cannot read the size of image file ", path, ": ", ec.message());
  if (size == 0) RCM_THROW("image file ", path, " is empty (0 bytes)");
  std::ifstream in(path, std::ios::binary);
  if (!in) RCM_THROW("cannot open image file ", path);
  std::vector<std::uint8_t> bytes(size);
  in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(size));
  if (!in || static_cast<std::uintmax_t>(in.gcount()) != size) {
    RCM_THROW("cannot read image file ", path, " (read ", in.gcount(), " of ", size, " bytes)");
  }
  return bytes;
}

std::uint32_t BigEndian32(const std::uint8_t* p) {
  return (std::uint32_t{p[0]} << 24) | (std::uint32_t{p[1]} << 16) | (std::uint32_t{p[2]} << 8) |
         std::uint32_t{p[3]};
}

// PNG: walks the chunks (length, type, data, CRC) up to IEND. False when a
// chunk runs past the end of the file or IEND is missing.
bool PngIsComplete(const std::vector<std::uint8_t>& b) {
  std::size_t pos = 8;
  while (pos + 12 <= b.size()) {
    const std::uint64_t length = BigEndian32(&b[pos]);
    const bool iend = std::equal(&b[pos + 4], &b[pos + 8], "IEND");
    const std::uint64_t end = pos + 12 + length;
    if (end > b.size()) return false;
    if (iend) return true;
    pos = static_cast<std::size_t>(end);
  }
  return false;
}

// JPEG: walks the marker segments and the entropy-coded data after each SOS
// up to EOI (FF D9). False when the data ends first.
bool JpegIsComplete(const std::vector<std::uint8_t>& b) {
  std::size_t pos = 2;  // after SOI
  const std::size_t n = b.size();
  while (pos + 1 < n) {
    if (b[pos] != 0xFF) return true;  // not a marker: malformed, let the decoder judge
    std::uint8_t marker = b[pos + 1];
    if (marker == 0xFF) {  // fill byte
      ++pos;
      continue;
    }
    if (marker == 0xD9) return true;                             // EOI
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7)) {  // no length
      pos += 2;
      continue;
    }
    if (pos + 4 > n) return false;
    const std::size_t length = (std::size_t{b[pos + 2]} << 8) | b[pos + 3];
    pos += 2 + length;
    if (pos > n) return false;
    if (marker == 0xDA) {  // SOS: skip the entropy-coded data up to the next real marker
      while (pos + 1 < n) {
        if (b[pos] == 0xFF) {
          const std::uint8_t next = b[pos + 1];
          if (next == 0x00 || next == 0xFF || (next >= 0xD0 && next <= 0xD7)) {
            pos += (next == 0xFF) ? 1 : 2;
            continue;
          }
          break;
        }
        ++pos;
      }
    }
  }
  return false;
}

void CheckComplete(const std::vector<std::uint8_t>& b, const std::string& path) {
  static const std::uint8_t kPng[8] = {0x89, 'P', 'N', 'G', 0x0D, 0x0A, 0x1A, 0x0A};
  if (b.size() >= 8 && std::equal(kPng, kPng + 8, b.begin())) {
    if (!PngIsComplete(b)) RCM_THROW("image file ", path, " is a truncated PNG (no IEND chunk)");
  } else if (b.size() >= 3 && b[0] == 0xFF && b[1] == 0xD8 && b[2] == 0xFF) {
    if (!JpegIsComplete(b)) RCM_THROW("image file ", path, " is a truncated JPEG (no EOI marker)");
  }
}

cv::Mat Decode(const std::string& path, int flags) {
  const std::vector<std::uint8_t> bytes = ReadBytes(path);
  CheckComplete(bytes, path);
  cv::Mat image;
  try {
    image = cv::imdecode(bytes, flags);
  } catch (const cv::Exception& e) {
    RCM_THROW("cannot decode image file ", path, ": ", e.what());
  }
  if (image.empty()) {
    RCM_THROW("image file ", path, " is corrupt or not in a format OpenCV reads");
  }
  return image;
}

// 8-bit copy of a 1/3/4-channel 8- or 16-bit image, channels unchanged.
cv::Mat To8Bit(const cv::Mat& image, const char* what) {
  RCM_CHECK(!image.empty(), what, ": the image is empty");
  const int channels = image.channels();
  if (channels != 1 && channels != 3 && channels != 4) {
    RCM_THROW(what, ": images must have 1, 3 or 4 channels, got ", channels);
  }
  if (image.depth() == CV_8U) return image;
  if (image.depth() == CV_16U) {
    cv::Mat out;
    image.convertTo(out, CV_8U, 1.0 / 257.0);
    return out;
  }
  RCM_THROW(what, ": images must be 8-bit or 16-bit unsigned, got OpenCV depth ", image.depth());
}

}  // namespace

cv::Mat ReadGrayImage(const std::string& path) {
  return ToGray(Decode(path, cv::IMREAD_GRAYSCALE));
}

cv::Mat ReadColorImage(const std::string& path) { return ToBgr(Decode(path, cv::IMREAD_COLOR)); }

cv::Mat ToGray(const cv::Mat& image) {
  const cv::Mat image8 = To8Bit(image, "ToGray");
  if (image8.channels() == 1) return image8;
  cv::Mat gray;
  cv::cvtColor(image8, gray, image8.channels() == 3 ? cv::COLOR_BGR2GRAY : cv::COLOR_BGRA2GRAY);
  return gray;
}

cv::Mat ToBgr(const cv::Mat& image) {
  const cv::Mat image8 = To8Bit(image, "ToBgr");
  if (image8.channels() == 3) return image8;
  cv::Mat bgr;
  cv::cvtColor(image8, bgr, image8.channels() == 1 ? cv::COLOR_GRAY2BGR : cv::COLOR_BGRA2BGR);
  return bgr;
}

void WriteImage(const std::string& path, const cv::Mat& image) {
  RCM_CHECK(!image.empty(), "nothing to write to ", path, ": the image is empty");
  const fs::path p(path);
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (ext != ".png" && ext != ".jpg" && ext != ".jpeg") {
    RCM_THROW("cannot write image ", path, ": the name must end in .png, .jpg or .jpeg");
  }
  const fs::path dir = p.parent_path();
  std::error_code ec;
  if (!dir.empty() && !fs::is_directory(dir, ec)) {
    RCM_THROW("cannot write image ", path, ": folder ", dir.string(), " does not exist");
  }
  bool ok = false;
  try {
    ok = cv::imwrite(path, image);
  } catch (const cv::Exception& e) {
    RCM_THROW("cannot write image ", path, ": ", e.what());
  }
  if (!ok) RCM_THROW("cannot write image ", path);
}

}  // namespace rcm
