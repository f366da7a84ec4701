// The `rcm` subcommands. Each lives in its own file and registers itself on
// the app with its options and callback; tools/rcm.cc calls them in turn.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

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

// Adds `--max-fine-std S` to `cmd`, writing *max_fine_std
// (MatcherOptions::max_fine_std); left out, it stays unset and RCM uses the
// weights' own calibrated bound, else keeps every match. Shared by `rcm
// match`, `rcm eval` and `rcm sfm` (defined in tools/match_command.cc).
void AddMaxFineStdOption(CLI::App* cmd, std::optional<float>* max_fine_std);

// Adds `--source-offset EVEN,ODD|none` to `cmd`, writing *source_offset
// (RCM's MatcherOptions::source_offset; none: 0,0); left out, RCM uses the
// weights' own. Shared with --max-fine-std (defined in tools/match_command.cc).
void AddSourceOffsetOption(CLI::App* cmd, std::optional<std::array<float, 2>>* source_offset);

// Adds `--scale-search none|F1,F2,...`, `--scale-search-below N`,
// `--zoom-gap G`, `--epipolar-band`, `--peak-ratio` and
// `--rotation-search-below` to `cmd`, writing matcher->scale_search,
// matcher->scale_search_below (rcm/matching/scale_search.h),
// matcher->zoom_gap (rcm/matching/overlap_zoom.h) and the others. Shared by `rcm match` and `rcm eval`
// (defined in tools/match_command.cc).
struct MatcherOptions;
void AddScaleSearchOption(CLI::App* cmd, MatcherOptions* matcher);

// Adds `--zoom-gap G` alone (matcher->zoom_gap): AddScaleSearchOption's and
// AddImageSetMatcherFlags' (defined in tools/match_command.cc).
void AddZoomGapOption(CLI::App* cmd, MatcherOptions* matcher);
// Adds --epipolar-band (MatcherOptions::epipolar_band); defined in tools/match_command.cc.
void AddEpipolarBandOption(CLI::App* cmd, MatcherOptions* matcher);
// Adds --peak-ratio (MatcherOptions::peak_ratio); defined in tools/match_command.cc.
void AddPeakRatioOption(CLI::App* cmd, MatcherOptions* matcher);
// Adds --rotation-search-below (MatcherOptions::rotation_search_below), part of
// AddScaleSearchOption's flags; defined in tools/match_command.cc.
void AddRotationSearchOption(CLI::App* cmd, MatcherOptions* matcher);

// Adds `--precision fp32|bf16` to `cmd`, writing *precision (RCM's
// MatcherOptions::precision). Shared by `rcm match`, `rcm eval` and `rcm sfm`
// (defined in tools/match_command.cc).
enum class Precision;
void AddPrecisionOption(CLI::App* cmd, Precision* precision);

// Adds the matcher flags of the commands that match image sets (`rcm sfm`,
// `rcm localize`): --weights, --resize (written to *resize, parsed by the
// caller with ParseResize), --max-keypoints, --match-threshold,
// --max-fine-std, --precision, --zoom-gap, --epipolar-band, --peak-ratio and
// --max-features, into *matcher (defined in tools/match_command.cc).
void AddImageSetMatcherFlags(CLI::App* cmd, MatcherOptions* matcher, std::string* resize);

// A subcommand's name and its line in `rcm --help`.
struct CommandSummary {
  const char* name;
  const char* description;
};

inline constexpr CommandSummary kPackCommand{
    "pack", "Pack training photos (or depth + pose pairs) into one safetensors file"};
inline constexpr CommandSummary kSynthPairsCommand{
    "synth-pairs",
    "Write a seeded validation set of synthetic homography pairs (viewpoint, 2-6x scale, "
    "illumination) in the HPatches layout"};
inline constexpr CommandSummary kImportBaseCommand{
    "import-base",
    "Convert a pretrained encoder + detector (MagicPoint, SuperPoint) into RCM's extractor names"};
inline constexpr CommandSummary kExportCommand{
    "export", "Write a training checkpoint's model as F16 inference weights (for models/)"};
inline constexpr CommandSummary kTrainCommand{
    "train",
    "Train RCM / RCM-Lite on homography pairs from a photo pack (see rcm/train/trainer.h)"};
inline constexpr CommandSummary kTrainDescriptorsCommand{
    "train-descriptors",
    "Train the descriptors before the matcher (dual-softmax NLL on GT cells and/or "
    "distillation from ALIKE), then initialise the matcher from them"};
inline constexpr CommandSummary kCeilingCommand{
    "ceiling",
    "GT coarse matches one-to-one vs many-to-one, with and without view switching "
    "(the paper's ceiling claim; docs/ceiling.md)"};

// The commands that run on LibTorch, in the order of `rcm --help` (pack and synth-pairs need
// OpenCV too). In the OpenCV build they live in librcm_torch_commands.so
// beside the executable, which `rcm` loads only when one of them is run: the
// rest of `rcm` does not link LibTorch, whose libraries take about 0.5 s to
// load, so that `rcm --help` and the OpenCV matchers start at once (RCM and
// ALIKE load it through rcm/matching/learned_matchers.h). Without OpenCV they
// are linked into `rcm`.
inline constexpr CommandSummary kAdaptCommand{
    "adapt",
    "Experimental: fit the shipped RCM to a map's own scene (rcm sfm output): fine-tune on "
    "its photos, judge on its held-aside pairs, keep the weights in the map only if they are "
    "better (on the maps measured so far it kept nothing: docs/localization.md)"};
inline constexpr CommandSummary kTorchCommands[] = {
    kPackCommand,  kSynthPairsCommand,       kImportBaseCommand, kExportCommand,
    kTrainCommand, kTrainDescriptorsCommand, kCeilingCommand,    kAdaptCommand};
inline constexpr char kTorchCommandsLibrary[] = "librcm_torch_commands.so";
// The library's C entry point, which calls AddTorchCommands.
inline constexpr char kTorchCommandsEntry[] = "rcm_add_torch_commands";

// Registers the LibTorch commands on `app` (tools/torch_commands.cc).
void AddTorchCommands(CLI::App& app);

// `rcm match IMG0 IMG1 ...` (tools/match_command.cc).
void AddMatchCommand(CLI::App& app);

// `rcm eval homography|pose ...` (tools/eval_command.cc).
void AddEvalCommand(CLI::App& app);

// `rcm pack PHOTO_DIR... --output PACK` / `--depth-pairs INDEX` (tools/pack_command.cc).
void AddPackCommand(CLI::App& app);
// `rcm synth-pairs --photos PACK --kind K --output DIR` (tools/synth_pairs_command.cc).
void AddSynthPairsCommand(CLI::App& app);

// `rcm train --photos PACK --output DIR ...` (tools/train_command.cc).
void AddTrainCommand(CLI::App& app);
// `rcm train-descriptors --photos PACK --output DIR ...` (tools/train_descriptors_command.cc).
void AddTrainDescriptorsCommand(CLI::App& app);

// `rcm sfm IMAGES --output DIR` and `rcm eval sfm DIR CAMERAS` (tools/sfm_command.cc).
void AddSfmCommand(CLI::App& app);
void AddEvalSfmCommand(CLI::App& eval);

// `rcm localize MAP ...` and `rcm eval localize RESULTS GROUND_TRUTH`
// (tools/localize_command.cc).
void AddLocalizeCommand(CLI::App& app);
void AddEvalLocalizeCommand(CLI::App& eval);
// `rcm eval retrieval CAMERAS --images DIR` (rcm/localization/retrieval_evaluation.h).
void AddEvalRetrievalCommand(CLI::App& eval);

// `rcm serve` (tools/serve_command.cc).
void AddServeCommand(CLI::App& app);

// `rcm export --weights CHECKPOINT --output MODEL` (tools/export_command.cc).
void AddExportCommand(CLI::App& app);

// `rcm import-base FILE --output BASE` (tools/import_base_command.cc).
void AddImportBaseCommand(CLI::App& app);

// `rcm ceiling --photos PACK ...` (tools/ceiling_command.cc).
void AddCeilingCommand(CLI::App& app);
// `rcm adapt MAP` (tools/adapt_command.cc; OpenCV builds only).
void AddAdaptCommand(CLI::App& app);

}  // namespace rcm
