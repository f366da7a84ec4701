// Shared by the fuzz targets: readers that take a path get the input as a
// file (in /dev/shm when it exists, so a run does not wear a disk).
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>

namespace rcm::fuzz {

// Where the scratch files and folders go.
inline const std::filesystem::path& ScratchRoot() {
  static const std::filesystem::path dir = std::filesystem::is_directory("/dev/shm")
                                               ? std::filesystem::path("/dev/shm")
                                               : std::filesystem::temp_directory_path();
  return dir;
}

// A per-process scratch file with `suffix`, rewritten with the data each call.
inline std::string WriteInput(const uint8_t* data, size_t size, const std::string& suffix) {
  const std::string path = (ScratchRoot() / ("rcm_fuzz_" + std::to_string(getpid()) + suffix)).string();
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f != nullptr) {
    if (size > 0) std::fwrite(data, 1, size, f);
    std::fclose(f);
  }
  return path;
}

// A per-process scratch folder `name`, created, for readers that take a folder.
inline std::filesystem::path ScratchFolder(const std::string& name) {
  const std::filesystem::path dir = ScratchRoot() / ("rcm_fuzz_" + name + "_" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  return dir;
}

}  // namespace rcm::fuzz
