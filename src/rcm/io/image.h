// Reading images for matching, with errors that name the file: OpenCV's
// imread returns an empty matrix on any failure, and decodes truncated files
// partially, so both cases are checked here.
#pragma once

#include <opencv2/core.hpp>
#include <cstdint>
#include <string>
#include <vector>

namespace rcm {

// Reads `path` as an 8-bit single-channel image (CV_8UC1). Colour images are
// converted with OpenCV's BGR->gray weights (ToGray), 16-bit ones scaled to
// 8 bits. Throws rcm::Error naming the path when the file is missing, is not a
// regular file, is empty, is truncated (PNG without IEND, JPEG without EOI),
// or cannot be decoded.
//
// Images larger than `max_pixels` (width × height, read from the file's
// header before decoding: PNG, JPEG, BMP, PNM, WebP, TIFF; other formats
// after) are refused, so a small file claiming huge dimensions (a
// decompression bomb) fails with a message instead of exhausting memory.
// The default is kDefaultMaxImagePixels, or $RCM_MAX_IMAGE_PIXELS when set.
inline constexpr long long kDefaultMaxImagePixels = 200'000'000;
long long MaxImagePixels();  // the default as configured
cv::Mat ReadGrayImage(const std::string& path, long long max_pixels = MaxImagePixels());

// The image's size from its header, without decoding; {0, 0} for a format
// not parsed here. Throws rcm::Error naming the path for a missing file.
cv::Size ReadImageSize(const std::string& path);

// The size an encoded image's header gives (PNG, JPEG, BMP, PNM, WebP, TIFF),
// without decoding; {0, 0} for another format or a header too short.
cv::Size ImageSizeFromHeader(const std::vector<std::uint8_t>& bytes);

// Decodes an image held in memory (an upload) with ReadGrayImage's checks:
// empty, truncated PNG/JPEG, corrupt, more than `max_pixels` by the header
// (before decoding) or after. 8-bit BGR when `color`, else 8-bit grey.
// `name` names it in messages ("image0"); throws rcm::Error.
cv::Mat DecodeImage(const std::vector<std::uint8_t>& bytes, bool color, long long max_pixels,
                    const std::string& name);

// Reads `path` as an 8-bit 3-channel BGR image (CV_8UC3); grey files are
// replicated into three channels. Same checks and errors as ReadGrayImage.
cv::Mat ReadColorImage(const std::string& path, long long max_pixels = MaxImagePixels());

// Converts an image with 1, 3 (BGR) or 4 (BGRA) channels of 8 or 16 bits to
// 8-bit grey (16-bit values are divided by 257, so 65535 maps to 255). An 8-bit
// grey image is returned as is (shared data, not a copy). Throws rcm::Error on
// an empty image or an unsupported depth or channel count.
cv::Mat ToGray(const cv::Mat& image);

// Converts like ToGray but to 8-bit BGR (CV_8UC3), for drawing.
cv::Mat ToBgr(const cv::Mat& image);

// Writes `image` to `path`; the format follows the extension (.png, .jpg,
// .jpeg). Throws rcm::Error naming the path when the folder does not exist,
// the extension is not one of those, or writing fails.
void WriteImage(const std::string& path, const cv::Mat& image);

}  // namespace rcm
