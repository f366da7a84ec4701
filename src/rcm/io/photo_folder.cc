#include "rcm/io/photo_folder.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <opencv2/imgproc.hpp>
#include <set>

#include "rcm/util/check.h"

namespace rcm {

namespace fs = std::filesystem;

bool IsPhotoFile(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  static const std::set<std::string> kExtensions = {".jpg", ".jpeg", ".png", ".ppm",
                                                    ".pgm", ".pbm",  ".pnm", ".bmp",
                                                    ".tif", ".tiff", ".webp"};
  return kExtensions.count(ext) > 0;
}

std::vector<std::string> ListPhotoFiles(const std::string& folder) {
  std::error_code ec;
  if (!fs::exists(folder, ec)) RCM_THROW("photo folder ", folder, " does not exist");
  if (!fs::is_directory(folder, ec)) RCM_THROW("photo folder ", folder, " is not a folder");
  std::vector<std::string> files;
  try {
    for (auto it = fs::recursive_directory_iterator(folder); it != fs::recursive_directory_iterator();
         ++it) {
      if (it->is_regular_file() && IsPhotoFile(it->path().string())) {
        // Lexically: fs::relative resolves symbolic links, and a linked photo
        // would be named by its target's path ("../../elsewhere/a.png").
        fs::path name = it->path().lexically_relative(folder);
        if (name.empty() || *name.begin() == "..") name = fs::relative(it->path(), folder);
        files.push_back(name.generic_string());
      }
    }
  } catch (const fs::filesystem_error& e) {
    RCM_THROW("cannot read photo folder ", folder, ": ", e.code().message());
  }
  if (files.empty()) {
    RCM_THROW("photo folder ", folder,
              " holds no photo (looked recursively for .jpg .jpeg .png .ppm .pgm .pbm .pnm .bmp "
              ".tif .tiff .webp)");
  }
  std::sort(files.begin(), files.end());
  return files;
}

cv::Mat FitLongSide(const cv::Mat& image, int max_side) {
  RCM_CHECK(max_side > 0, "max_side must be positive, got ", max_side);
  const int long_side = std::max(image.cols, image.rows);
  if (long_side <= max_side) return image;
  const double s = static_cast<double>(max_side) / long_side;
  const cv::Size size(std::max(1, static_cast<int>(std::lround(image.cols * s))),
                      std::max(1, static_cast<int>(std::lround(image.rows * s))));
  cv::Mat out;
  cv::resize(image, out, size, 0, 0, cv::INTER_AREA);
  return out;
}

}  // namespace rcm
