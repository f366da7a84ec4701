// Writing a whole text file so that readers never see half of it.
#pragma once

#include <filesystem>
#include <fstream>
#include <string>
#include <system_error>

#include "rcm/util/check.h"

namespace rcm {

// Writes `text` to PATH.tmp and renames it over `path`. Throws rcm::Error
// naming `path` when the file cannot be written (PATH.tmp is then removed).
inline void WriteTextFileAtomically(const std::filesystem::path& path, const std::string& text) {
  const std::filesystem::path tmp = path.string() + ".tmp";
  bool good = false;
  {
    std::ofstream out(tmp, std::ios::trunc);
    out << text;
    out.close();
    good = out.good();
  }
  std::error_code ec;
  if (good) std::filesystem::rename(tmp, path, ec);
  if (!good || ec) {
    std::filesystem::remove(tmp, ec);
    RCM_THROW("cannot write ", path.string());
  }
}

}  // namespace rcm
