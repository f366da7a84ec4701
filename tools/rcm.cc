// rcm: the command line. Subcommands register themselves (tools/commands.h);
// every rcm::Error or other exception becomes one line on stderr and exit
// status 1, CLI11's parse errors keep CLI11's usual messages and statuses.
#include <CLI/CLI.hpp>
#include <exception>
#include <iostream>

#include "rcm/util/malloc_tuning.h"
#include "tools/commands.h"

#ifndef RCM_VERSION
#define RCM_VERSION "unknown"
#endif

int main(int argc, char** argv) {
  rcm::KeepFreedMemoryForReuse();
  CLI::App app{"rcm: semi-sparse local feature matching (RCM, Lu & Du, ECCV 2024)", "rcm"};
  app.set_version_flag("--version", "rcm " RCM_VERSION);
  app.require_subcommand(1);

#if RCM_WITH_OPENCV
  rcm::AddMatchCommand(app);
  rcm::AddEvalCommand(app);
  rcm::AddPackCommand(app);
  rcm::AddSfmCommand(app);
#endif
  rcm::AddImportBaseCommand(app);
  rcm::AddExportCommand(app);
  rcm::AddTrainCommand(app);
  rcm::AddTrainDescriptorsCommand(app);
  rcm::AddCeilingCommand(app);

  try {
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
  return 0;
}
