// The photo folder an rcm sfm run read, recorded in its output folder, so that
// the output is a map as it is: `rcm localize MAP` finds the map's images
// without --map-images.
#pragma once

#include <string>

namespace rcm {

// In the rcm sfm output folder: {"absolute": ..., "relative": ...}, the image
// folder as an absolute path and relative to the output folder.
inline constexpr char kSfmImageFolderFile[] = "image_folder.json";

// Writes output/image_folder.json for the image folder `images`. Throws
// rcm::Error naming the file when it cannot be written.
void WriteSfmImageFolder(const std::string& output, const std::string& images);

// The image folder recorded in the map folder `map`: the relative path first
// (a map moved together with its images, keeping their places relative to
// each other, still resolves), then the absolute one (a map moved alone).
// "" when `map` holds no record (a COLMAP model made elsewhere). Throws
// rcm::Error naming both paths when neither is a folder, or the record is
// unreadable.
std::string FindSfmImageFolder(const std::string& map);

// The folder a map's image names are relative to: `given` when it is not
// empty, else the one recorded in `map` (FindSfmImageFolder). Throws
// rcm::Error naming `map` and asking for --map-images when there is neither
// (a COLMAP model made elsewhere). Whether it exists is the caller's check.
std::string MapImageFolder(const std::string& map, const std::string& given);

}  // namespace rcm
