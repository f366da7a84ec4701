// The LibTorch commands (tools/commands.h): registered by `rcm` itself when
// built without OpenCV, else through this library's C entry point, which
// `rcm` calls after loading it.
#include "tools/commands.h"

namespace rcm {

void AddTorchCommands(CLI::App& app) {
#if RCM_WITH_OPENCV
  AddPackCommand(app);
  AddSynthPairsCommand(app);
  AddAdaptCommand(app);
#endif
  AddImportBaseCommand(app);
  AddExportCommand(app);
  AddTrainCommand(app);
  AddTrainDescriptorsCommand(app);
  AddCeilingCommand(app);
}

}  // namespace rcm

#if RCM_WITH_OPENCV
extern "C" void rcm_add_torch_commands(CLI::App* app) { rcm::AddTorchCommands(*app); }
#endif
