#include "rcm/packs/photo_folder_pack.h"

#include <cstring>
#include <filesystem>

#include "rcm/io/image.h"
#include "rcm/train/photo_pack.h"
#include "rcm/util/check.h"

namespace rcm {

namespace fs = std::filesystem;

void PackPhotosOptions::Check() const {
  RCM_CHECK(max_side >= 16, "--max-side must be at least 16, got ", max_side);
  RCM_CHECK(val_fraction >= 0 && val_fraction < 1, "--val-fraction must be in [0, 1), got ",
            val_fraction);
}

PackSummary PackPhotoFolders(const std::vector<std::string>& folders, const std::string& output,
                             const PackPhotosOptions& options, std::ostream* log) {
  options.Check();
  RCM_CHECK(!folders.empty(), "no photo folder given");
  RCM_CHECK(!output.empty(), "no output file given");
  std::error_code ec;
  if (fs::is_directory(output, ec)) RCM_THROW("output ", output, " is a folder");
  const fs::path out_dir = fs::absolute(output).parent_path();
  if (!fs::is_directory(out_dir, ec)) {
    RCM_THROW("cannot write ", output, ": folder ", out_dir.string(), " does not exist");
  }

  // List everything first: a bad folder fails before any decoding.
  std::vector<std::vector<std::string>> files;
  for (const auto& folder : folders) files.push_back(ListPhotoFiles(folder));
  const fs::path out_abs = fs::weakly_canonical(fs::absolute(output));
  for (size_t f = 0; f < folders.size(); ++f) {
    for (const auto& name : files[f]) {
      if (fs::weakly_canonical(fs::absolute(fs::path(folders[f]) / name)) == out_abs) {
        RCM_THROW("refusing to write the pack over input photo ", output);
      }
    }
  }
  if (fs::exists(output, ec) && !options.force) {
    RCM_THROW("output ", output, " exists; pass --force to replace it");
  }

  PhotoPack pack;
  pack.val_fraction = options.val_fraction;
  pack.seed = options.seed;
  pack.max_side = options.max_side;
  PackSummary summary;
  for (size_t f = 0; f < folders.size(); ++f) {
    int64_t readable = 0;
    for (const auto& name : files[f]) {
      const std::string path = (fs::path(folders[f]) / name).string();
      cv::Mat gray;
      try {
        gray = ReadGrayImage(path);
      } catch (const Error& e) {
        summary.warnings.push_back(std::string("skipped unreadable photo: ") + e.what());
        if (log != nullptr) *log << "warning: " << summary.warnings.back() << "\n";
        ++summary.skipped;
        continue;
      }
      ++readable;
      const cv::Mat small = FitLongSide(gray, options.max_side);
      summary.resized += small.data != gray.data;
      PackedPhoto p;
      p.name = name;
      p.folder = folders[f];
      p.split = SplitForName(name, options.val_fraction, options.seed);
      p.pixels = torch::empty({small.rows, small.cols}, torch::kUInt8);
      const cv::Mat continuous = small.isContinuous() ? small : small.clone();
      std::memcpy(p.pixels.data_ptr<uint8_t>(), continuous.data,
                  static_cast<size_t>(small.rows) * small.cols);
      (p.split == PhotoSplit::kVal ? summary.val : summary.train) += 1;
      summary.pixel_bytes += p.pixels.numel();
      pack.photos.push_back(std::move(p));
    }
    if (readable == 0) {
      RCM_THROW("photo folder ", folders[f], " has no readable photo (", files[f].size(),
                " files failed to decode; first: ", summary.warnings.back(), ")");
    }
  }
  summary.photos = pack.size();
  WritePhotoPack(output, pack);
  summary.file_bytes = static_cast<int64_t>(fs::file_size(output));
  return summary;
}

}  // namespace rcm
