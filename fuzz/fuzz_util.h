// Shared by the fuzz targets: readers that take a path get the input as a
// file (in /dev/shm when it exists, so a run does not wear a disk).
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>

namespace rcm::fuzz {

// A per-process scratch file with `suffix`, rewritten with the data each call.
inline std::string WriteInput(const uint8_t* data, size_t size, const std::string& suffix) {
  static const std::string dir =
      std::filesystem::is_directory("/dev/shm") ? "/dev/shm" : std::filesystem::temp_directory_path().string();
  const std::string path = dir + "/rcm_fuzz_" + std::to_string(getpid()) + suffix;
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f != nullptr) {
    if (size > 0) std::fwrite(data, 1, size, f);
    std::fclose(f);
  }
  return path;
}

}  // namespace rcm::fuzz
