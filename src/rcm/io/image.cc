#include "rcm/io/image.h"

#include <algorithm>
#include <cctype>
#include <cstdint>
#include <cstdlib>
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

// `what` names the image in messages ("image file PATH", "image0 (upload)").
void CheckComplete(const std::vector<std::uint8_t>& b, const std::string& what) {
  static const std::uint8_t kPng[8] = {0x89, 'P', 'N', 'G', 0x0D, 0x0A, 0x1A, 0x0A};
  if (b.size() >= 8 && std::equal(kPng, kPng + 8, b.begin())) {
    if (!PngIsComplete(b)) RCM_THROW(what, " is a truncated PNG (no IEND chunk)");
  } else if (b.size() >= 3 && b[0] == 0xFF && b[1] == 0xD8 && b[2] == 0xFF) {
    if (!JpegIsComplete(b)) RCM_THROW(what, " is a truncated JPEG (no EOI marker)");
  }
}

std::uint32_t LittleEndian32(const std::uint8_t* p) {
  return std::uint32_t{p[0]} | (std::uint32_t{p[1]} << 8) | (std::uint32_t{p[2]} << 16) |
         (std::uint32_t{p[3]} << 24);
}

// Width and height from the header of PNG, JPEG, BMP, PNM, WebP or TIFF
// bytes; {0, 0} when the format is another or the header is cut short.
cv::Size HeaderSize(const std::vector<std::uint8_t>& b) {
  const std::size_t n = b.size();
  static const std::uint8_t kPng[8] = {0x89, 'P', 'N', 'G', 0x0D, 0x0A, 0x1A, 0x0A};
  auto size = [](std::uint64_t w, std::uint64_t h) {
    const std::uint64_t cap = 1u << 30;  // fits cv::Size; larger still counts as huge
    return cv::Size(static_cast<int>(std::min(w, cap)), static_cast<int>(std::min(h, cap)));
  };
  if (n >= 24 && std::equal(kPng, kPng + 8, b.begin()) && std::equal(&b[12], &b[16], "IHDR")) {
    return size(BigEndian32(&b[16]), BigEndian32(&b[20]));
  }
  if (n >= 4 && b[0] == 0xFF && b[1] == 0xD8) {  // JPEG: the first SOFn segment
    std::size_t pos = 2;
    while (pos + 9 < n && b[pos] == 0xFF) {
      const std::uint8_t m = b[pos + 1];
      if (m == 0xFF) {
        ++pos;
        continue;
      }
      const std::size_t len = (std::size_t{b[pos + 2]} << 8) | b[pos + 3];
      if (m >= 0xC0 && m <= 0xCF && m != 0xC4 && m != 0xC8 && m != 0xCC) {
        return size((std::size_t{b[pos + 7]} << 8) | b[pos + 8],
                    (std::size_t{b[pos + 5]} << 8) | b[pos + 6]);
      }
      if (m == 0xDA || len < 2) break;
      pos += 2 + len;
    }
    return {};
  }
  if (n >= 26 && b[0] == 'B' && b[1] == 'M') {
    const auto w = static_cast<std::int32_t>(LittleEndian32(&b[18]));
    const auto h = static_cast<std::int32_t>(LittleEndian32(&b[22]));
    return size(static_cast<std::uint64_t>(std::abs(static_cast<std::int64_t>(w))),
                static_cast<std::uint64_t>(std::abs(static_cast<std::int64_t>(h))));
  }
  if (n >= 3 && b[0] == 'P' && b[1] >= '1' && b[1] <= '6') {  // PNM: "P5 W H ..."
    std::uint64_t v[2] = {0, 0};
    std::size_t pos = 2;
    for (int k = 0; k < 2; ++k) {
      while (pos < n && (std::isspace(b[pos]) || b[pos] == '#')) {
        if (b[pos] == '#') {
          while (pos < n && b[pos] != '\n') ++pos;
        } else {
          ++pos;
        }
      }
      if (pos >= n || !std::isdigit(b[pos])) return {};
      while (pos < n && std::isdigit(b[pos]) && v[k] < (1ull << 40)) v[k] = v[k] * 10 + (b[pos++] - '0');
    }
    return size(v[0], v[1]);
  }
  if (n >= 30 && std::equal(&b[0], &b[4], "RIFF") && std::equal(&b[8], &b[12], "WEBP")) {
    if (std::equal(&b[12], &b[16], "VP8X")) {
      return size(1 + (b[24] | (b[25] << 8) | (b[26] << 16)),
                  1 + (b[27] | (b[28] << 8) | (b[29] << 16)));
    }
    if (std::equal(&b[12], &b[16], "VP8L") && n >= 25) {
      const std::uint32_t bits = LittleEndian32(&b[21]);
      return size((bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1);
    }
    if (std::equal(&b[12], &b[16], "VP8 ")) {
      return size((b[26] | (b[27] << 8)) & 0x3FFF, (b[28] | (b[29] << 8)) & 0x3FFF);
    }
    return {};
  }
  if (n >= 8 && ((b[0] == 'I' && b[1] == 'I') || (b[0] == 'M' && b[1] == 'M'))) {  // TIFF IFD0
    const bool le = b[0] == 'I';
    auto u16 = [&](std::size_t at) -> std::uint32_t {
      return le ? b[at] | (b[at + 1] << 8) : (b[at] << 8) | b[at + 1];
    };
    auto u32 = [&](std::size_t at) -> std::uint32_t {
      return le ? LittleEndian32(&b[at]) : BigEndian32(&b[at]);
    };
    if (u16(2) != 42) return {};
    const std::size_t ifd = u32(4);
    if (ifd + 2 > n) return {};
    std::uint64_t w = 0, h = 0;
    const std::uint32_t count = u16(ifd);
    for (std::uint32_t i = 0; i < count && ifd + 2 + 12 * (i + 1) <= n; ++i) {
      const std::size_t e = ifd + 2 + 12 * i;
      const std::uint32_t tag = u16(e), type = u16(e + 2);
      const std::uint64_t value = type == 3 ? u16(e + 8) : u32(e + 8);
      if (tag == 256) w = value;
      if (tag == 257) h = value;
    }
    return size(w, h);
  }
  return {};
}

void CheckPixels(const cv::Size& s, long long max_pixels, const std::string& what,
                 const char* how_to_raise) {
  const long long pixels = static_cast<long long>(s.width) * s.height;
  if (max_pixels > 0 && pixels > max_pixels) {
    RCM_THROW(what, " is ", s.width, "x", s.height, " (", pixels,
              " pixels), more than the limit of ", max_pixels,
              " pixels; refusing to decode it (", how_to_raise, ")");
  }
}

cv::Mat DecodeBytes(const std::vector<std::uint8_t>& bytes, int flags, long long max_pixels,
                    const std::string& what, const char* how_to_raise) {
  CheckPixels(HeaderSize(bytes), max_pixels, what, how_to_raise);
  CheckComplete(bytes, what);
  cv::Mat image;
  try {
    image = cv::imdecode(bytes, flags);
  } catch (const cv::Exception& e) {
    RCM_THROW("cannot decode ", what, ": ", e.what());
  }
  if (image.empty()) RCM_THROW(what, " is corrupt or not in a format OpenCV reads");
  CheckPixels(image.size(), max_pixels, what, how_to_raise);
  return image;
}

constexpr const char* kRaiseFileLimit = "set RCM_MAX_IMAGE_PIXELS to raise the limit";

cv::Mat Decode(const std::string& path, int flags, long long max_pixels) {
  return DecodeBytes(ReadBytes(path), flags, max_pixels, "image file " + path, kRaiseFileLimit);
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

long long MaxImagePixels() {
  const char* env = std::getenv("RCM_MAX_IMAGE_PIXELS");
  if (env == nullptr || *env == 0) return kDefaultMaxImagePixels;
  char* end = nullptr;
  const long long v = std::strtoll(env, &end, 10);
  RCM_CHECK(end != env && *end == 0 && v > 0, "RCM_MAX_IMAGE_PIXELS must be a positive whole "
            "number, got '", env, "'");
  return v;
}

cv::Size ReadImageSize(const std::string& path) { return HeaderSize(ReadBytes(path)); }

cv::Size ImageSizeFromHeader(const std::vector<std::uint8_t>& bytes) { return HeaderSize(bytes); }

cv::Mat DecodeImage(const std::vector<std::uint8_t>& bytes, bool color, long long max_pixels,
                    const std::string& name) {
  RCM_CHECK(!bytes.empty(), name, " is empty (0 bytes)");
  const cv::Mat image = DecodeBytes(bytes, color ? cv::IMREAD_COLOR : cv::IMREAD_GRAYSCALE,
                                    max_pixels, name, "the limit is the caller's");
  return color ? ToBgr(image) : ToGray(image);
}

cv::Mat ReadGrayImage(const std::string& path, long long max_pixels) {
  return ToGray(Decode(path, cv::IMREAD_GRAYSCALE, max_pixels));
}

cv::Mat ReadColorImage(const std::string& path, long long max_pixels) {
  return ToBgr(Decode(path, cv::IMREAD_COLOR, max_pixels));
}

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
