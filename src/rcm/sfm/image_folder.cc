#include "rcm/sfm/image_folder.h"

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "rcm/util/check.h"

namespace rcm {

namespace fs = std::filesystem;

void WriteSfmImageFolder(const std::string& output, const std::string& images) {
  const fs::path absolute = fs::weakly_canonical(fs::absolute(images));
  const fs::path relative = absolute.lexically_relative(fs::weakly_canonical(fs::absolute(output)));
  const nlohmann::ordered_json j = {{"absolute", absolute.string()},
                                    {"relative", relative.string()}};
  const fs::path file = fs::path(output) / kSfmImageFolderFile;
  std::ofstream out(file);
  out << j.dump(1) << "\n";
  RCM_CHECK(out.good(), "cannot write ", file.string());
}

std::string FindSfmImageFolder(const std::string& map) {
  const fs::path file = fs::path(map) / kSfmImageFolderFile;
  std::error_code ec;
  if (!fs::is_regular_file(file, ec)) return "";
  nlohmann::json j;
  try {
    std::ifstream in(file);
    j = nlohmann::json::parse(in);
  } catch (const std::exception& e) {
    RCM_THROW("cannot read ", file.string(), ": ", e.what());
  }
  const auto text = [&](const char* key) {
    RCM_CHECK(j.is_object() && j.contains(key) && j[key].is_string(), file.string(), " has no '",
              key, "' string");
    return j[key].get<std::string>();
  };
  const std::string relative = text("relative"), absolute = text("absolute");
  const fs::path moved = (fs::path(map) / relative).lexically_normal();
  if (!relative.empty() && fs::is_directory(moved, ec)) return moved.string();
  if (fs::is_directory(absolute, ec)) return absolute;
  RCM_THROW("the map's images are not where rcm sfm read them: neither ", moved.string(),
            " (beside the map, as recorded in ", file.string(), ") nor ", absolute,
            " is a folder; pass --map-images DIR");
}

std::string MapImageFolder(const std::string& map, const std::string& given) {
  if (!given.empty()) return given;
  const std::string recorded = FindSfmImageFolder(map);
  RCM_CHECK(!recorded.empty(), "no map image folder given: ", map, " holds no ",
            kSfmImageFolderFile, " (an rcm sfm output records its images there); pass "
            "--map-images DIR, the folder the map's image names are relative to");
  return recorded;
}

}  // namespace rcm
