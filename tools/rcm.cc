// rcm: the command line. Subcommands register themselves (tools/commands.h);
// every rcm::Error or other exception becomes one line on stderr and exit
// status 1, CLI11's parse errors keep CLI11's usual messages and statuses.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <filesystem>
#include <iostream>
#include <string>

#include "rcm/util/malloc_tuning.h"
#include "tools/commands.h"

#if RCM_WITH_OPENCV
#include "rcm/util/shared_library.h"
#endif

#ifndef RCM_VERSION
#define RCM_VERSION "unknown"
#endif
#ifndef RCM_TORCH_COMMANDS_FROM_BINDIR
#define RCM_TORCH_COMMANDS_FROM_BINDIR "../lib/rcm"
#endif

namespace {

#if RCM_WITH_OPENCV
// True when the subcommand (the first argument that is not an option: the
// app's own options take no values) is one of the LibTorch commands.
bool RunsTorchCommand(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    if (argv[i][0] == '-') continue;
    for (const rcm::CommandSummary& c : rcm::kTorchCommands) {
      if (std::strcmp(argv[i], c.name) == 0) return true;
    }
    return false;
  }
  return false;
}

// The LibTorch commands, loaded when one of them runs; otherwise only their
// names and descriptions, for `rcm --help`.
void AddTorchCommandsWhenRun(CLI::App& app, int argc, char** argv) {
  if (!RunsTorchCommand(argc, argv)) {
    for (const rcm::CommandSummary& c : rcm::kTorchCommands) {
      app.add_subcommand(c.name, c.description);
    }
    return;
  }
  // Beside the executable in the build tree; in lib/rcm/ when installed.
  std::string folder = rcm::FolderOfExecutable();
  const std::filesystem::path installed =
      std::filesystem::path(folder) / RCM_TORCH_COMMANDS_FROM_BINDIR;
  std::error_code ec;
  if (!std::filesystem::exists(std::filesystem::path(folder) / rcm::kTorchCommandsLibrary, ec) &&
      std::filesystem::exists(installed / rcm::kTorchCommandsLibrary, ec)) {
    folder = installed.lexically_normal().string();
  }
  void* library = rcm::OpenSharedLibrary(folder, rcm::kTorchCommandsLibrary,
                                         "rcm's LibTorch commands");
  auto add = reinterpret_cast<void (*)(CLI::App*)>(
      rcm::SharedLibrarySymbol(library, rcm::kTorchCommandsLibrary, rcm::kTorchCommandsEntry));
  add(&app);
}
#endif

}  // namespace

int main(int argc, char** argv) {
  rcm::KeepFreedMemoryForReuse();
  CLI::App app{"rcm: semi-sparse local feature matching (RCM, Lu & Du, ECCV 2024)", "rcm"};
  app.set_version_flag("--version", "rcm " RCM_VERSION);
  app.require_subcommand(1);

  try {
#if RCM_WITH_OPENCV
    rcm::AddMatchCommand(app);
    rcm::AddEvalCommand(app);
    rcm::AddSfmCommand(app);
    rcm::AddLocalizeCommand(app);
    rcm::AddServeCommand(app);
    AddTorchCommandsWhenRun(app, argc, argv);
#else
    rcm::AddTorchCommands(app);
#endif
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::cerr << "rcm: error: " << e.what() << std::endl;
    return 1;
  } catch (...) {
    std::cerr << "rcm: error: unknown exception" << std::endl;
    return 1;
  }
  // Everything is written and closed; skip tearing down what LibTorch and
  // oneDNN built (thread pools, kernel caches, the model's memory), which
  // takes about 0.1 s after a pair and changes nothing a user sees.
  std::cout.flush();
  std::cerr.flush();
  std::fflush(nullptr);
  std::_Exit(0);
}
