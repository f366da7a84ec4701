// The `rcm` subcommands. Each lives in its own file and registers itself on
// the app with its options and callback; tools/rcm.cc calls them in turn.
#pragma once

#include <optional>
#include <string>

namespace CLI {
class App;
}

namespace rcm {

// The value of a --resize flag: "none" -> 0, else a positive whole number of
// pixels (the long side); throws rcm::Error naming the flag otherwise.
// Shared by `rcm match` and `rcm eval` (defined in tools/match_command.cc).
int ParseResize(const std::string& value);

// Adds `--match-threshold P` to `cmd`, writing *threshold (which must outlive
// the parse); left out, *threshold stays unset and RCM uses the weights' own
// calibrated threshold. Shared by `rcm match`, `rcm eval` and `rcm sfm`
// (defined in tools/match_command.cc).
void AddMatchThresholdOption(CLI::App* cmd, std::optional<float>* threshold);

// Adds `--precision fp32|bf16` to `cmd`, writing *precision (RCM's
// MatcherOptions::precision). Shared by `rcm match`, `rcm eval` and `rcm sfm`
// (defined in tools/match_command.cc).
enum class Precision;
void AddPrecisionOption(CLI::App* cmd, Precision* precision);

// `rcm match IMG0 IMG1 ...` (tools/match_command.cc).
void AddMatchCommand(CLI::App& app);

// `rcm eval homography|pose ...` (tools/eval_command.cc).
void AddEvalCommand(CLI::App& app);

// `rcm pack PHOTO_DIR... --output PACK` / `--depth-pairs INDEX` (tools/pack_command.cc).
void AddPackCommand(CLI::App& app);

// `rcm train --photos PACK --output DIR ...` (tools/train_command.cc).
void AddTrainCommand(CLI::App& app);
// `rcm train-descriptors --photos PACK --output DIR ...` (tools/train_descriptors_command.cc).
void AddTrainDescriptorsCommand(CLI::App& app);

// `rcm sfm IMAGES --output DIR` and `rcm eval sfm DIR CAMERAS` (tools/sfm_command.cc).
void AddSfmCommand(CLI::App& app);
void AddEvalSfmCommand(CLI::App& eval);

// `rcm export --weights CHECKPOINT --output MODEL` (tools/export_command.cc).
void AddExportCommand(CLI::App& app);

// `rcm import-base FILE --output BASE` (tools/import_base_command.cc).
void AddImportBaseCommand(CLI::App& app);

// `rcm ceiling --photos PACK ...` (tools/ceiling_command.cc).
void AddCeilingCommand(CLI::App& app);

}  // namespace rcm
