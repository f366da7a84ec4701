#include "rcm/sfm/colmap_runner.h"

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <deque>
#include <fstream>
#include <sstream>

#include "rcm/util/check.h"

namespace rcm {

namespace fs = std::filesystem;

namespace {

std::string FindOnPath(const std::string& name) {
  if (name.find('/') != std::string::npos) {
    return access(name.c_str(), X_OK) == 0 ? name : "";
  }
  const char* path = std::getenv("PATH");
  std::stringstream dirs(path ? path : "/usr/bin:/bin");
  for (std::string dir; std::getline(dirs, dir, ':');) {
    const std::string candidate = (fs::path(dir.empty() ? "." : dir) / name).string();
    if (access(candidate.c_str(), X_OK) == 0) return candidate;
  }
  return "";
}

std::string LastLines(const fs::path& log, int n) {
  std::ifstream in(log);
  std::deque<std::string> lines;
  for (std::string line; std::getline(in, line);) {
    lines.push_back(line);
    if (static_cast<int>(lines.size()) > n) lines.pop_front();
  }
  std::string out;
  for (const auto& l : lines) out += "\n  " + l;
  return out;
}

}  // namespace

bool ColmapRunner::Available() const { return !FindOnPath(executable).empty(); }

void ColmapRunner::Run(const std::string& command, const std::vector<std::string>& args) const {
  const std::string exe = FindOnPath(executable);
  RCM_CHECK(!exe.empty(), "COLMAP executable '", executable,
            "' not found (Debian: apt install colmap; or pass --colmap PATH)");
  const fs::path log = log_dir / (command + ".log");
  std::vector<std::string> all = {exe, command};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t pid = fork();
  RCM_CHECK(pid >= 0, "cannot start ", exe, " ", command);
  if (pid == 0) {
    const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
      dup2(fd, STDOUT_FILENO);
      dup2(fd, STDERR_FILENO);
      close(fd);
    }
    setenv("QT_QPA_PLATFORM", "offscreen", 1);
    execv(exe.c_str(), argv.data());
    _exit(127);
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    RCM_CHECK(errno == EINTR, "waiting for ", exe, " ", command, " failed");
  }
  const bool ok = WIFEXITED(status) && WEXITSTATUS(status) == 0;
  RCM_CHECK(ok, "colmap ", command, " failed (",
            WIFEXITED(status) ? "exit status " + std::to_string(WEXITSTATUS(status))
                              : "killed by signal " + std::to_string(WTERMSIG(status)),
            "); its log is ", log.string(), ":", LastLines(log, 8));
}

}  // namespace rcm
