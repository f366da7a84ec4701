// Folders of photos: listing them (rcm sfm, rcm pack) and downsizing (rcm
// pack: packs/photo_folder_pack.h). OpenCV only.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace rcm {

// True for the extensions packed (case-insensitive): .jpg .jpeg .png .ppm
// .pgm .pbm .pnm .bmp .tif .tiff .webp.
bool IsPhotoFile(const std::string& path);

// The photo files under `folder`, recursively, as '/'-separated paths relative
// to it, sorted. Throws rcm::Error naming the folder when it does not exist, is
// not a folder, cannot be read, or holds no photo file.
std::vector<std::string> ListPhotoFiles(const std::string& folder);

// Shrinks `image` with area averaging so that its long side is at most
// `max_side` (rounded sizes, at least 1 px); smaller images are returned as is.
cv::Mat FitLongSide(const cv::Mat& image, int max_side);

}  // namespace rcm
