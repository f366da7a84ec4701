// Running the COLMAP 3.8 command line (Debian's `colmap`, headless: Qt gets
// QT_QPA_PLATFORM=offscreen), each call logged to a file.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace rcm {

struct ColmapRunner {
  // The executable (a name looked up on PATH, or a path).
  std::string executable = "colmap";
  // Where each command's output goes: <log_dir>/<command>.log.
  std::filesystem::path log_dir;

  // Whether the executable can be found.
  bool Available() const;
  // Runs `colmap command args...`; throws rcm::Error naming the command, its
  // exit status and the log (with its last lines) when it fails or cannot start.
  void Run(const std::string& command, const std::vector<std::string>& args) const;
};

}  // namespace rcm
