// The focal length of a photo from its EXIF data (JPEG APP1), in pixels of
// the image as stored: from FocalLengthIn35mmFilm (f35 / 36 mm · long side),
// else from FocalLength with FocalPlaneXResolution and its unit. COLMAP's
// feature extractor does the same with its own EXIF reader.
#pragma once

#include <filesystem>
#include <optional>

namespace rcm {

// nullopt when the file is not a JPEG, has no EXIF, or no usable tags.
// Never throws for a malformed EXIF block (it is ignored).
std::optional<double> ExifFocalLengthPixels(const std::filesystem::path& path, int width,
                                            int height);

}  // namespace rcm
