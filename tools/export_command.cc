// `rcm export --weights CHECKPOINT --output MODEL`: a training checkpoint (or
// any weights file LoadRcmModel reads) as the F16 inference weights that
// models/ ships and `rcm match --weights` loads (state dict only, no
// optimizer state: a fifth of the checkpoint's size). With --interpolate-from
// BASE --alpha A it writes (1 - A) * BASE + A * WEIGHTS instead (WiSE-FT's
// weight-space interpolation, rcm/train/weight_interpolation.h).
#include <CLI/CLI.hpp>
#include <array>
#include <filesystem>
#include <iostream>
#include <memory>
#include <optional>
#include <sstream>
#include <string>

#include "rcm/io/safetensors_metadata.h"
#include "rcm/model/model_metadata.h"
#include "rcm/model/rcm_model.h"
#include "rcm/train/checkpoint.h"
#include "rcm/train/weight_interpolation.h"
#include "rcm/util/check.h"
#include "tools/commands.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

struct ExportOptions {
  std::string weights, output;
  // Stored as the metadata's match_threshold (kMatchThresholdKey): the
  // threshold `rcm match` uses with these weights unless told otherwise.
  // Unset: an inference file's own entry is kept; a checkpoint gets none.
  std::optional<float> match_threshold;
  // Stored as the metadata's max_fine_std (kMaxFineStdKey): the fine-stage
  // bound `rcm match` applies with these weights unless told otherwise
  // (MatcherOptions::max_fine_std). Unset: as match_threshold.
  std::optional<float> max_fine_std;
  // Stored as the metadata's zoom_gap (kZoomGapKey): the overlap zoom `rcm
  // match` and `rcm eval` run with these weights unless told otherwise
  // (MatcherOptions::zoom_gap). Unset: as match_threshold.
  std::optional<float> zoom_gap;
  // Stored as the metadata's epipolar_band (kEpipolarBandKey): the
  // epipolar-guided pass every RCM matcher runs with these weights unless
  // told otherwise (MatcherOptions::epipolar_band). Unset: as match_threshold.
  std::optional<float> epipolar_band;
  // Stored as the metadata's peak_ratio (kPeakRatioKey): the assignment's
  // ratio test every RCM matcher applies with these weights unless told
  // otherwise (MatcherOptions::peak_ratio). Unset: as match_threshold.
  std::optional<float> peak_ratio;
  // Stored as the metadata's rotation_search_below (kRotationSearchBelowKey):
  // the rotation search `rcm match` and `rcm eval` (two images) run with these
  // weights unless told otherwise (MatcherOptions::rotation_search_below).
  // Unset: as match_threshold.
  std::optional<int> rotation_search_below;
  // Stored as the metadata's source_offset (kSourceOffsetKey), "EVEN,ODD":
  // the source offset every RCM matcher applies with these weights unless
  // told otherwise (MatcherOptions::source_offset). Unset: as match_threshold.
  std::string source_offset;
  // Weights of the same variant to interpolate from (usually the model
  // --weights was fine-tuned from); empty: export --weights as it is.
  std::string interpolate_from;
  // With interpolate_from: the share of --weights, (1 - alpha) of the base.
  double alpha = 0.5;
  bool force = false;
};

void RunExport(const ExportOptions& o) {
  std::error_code ec;
  RCM_CHECK(fs::exists(o.weights, ec), "weights file ", o.weights, " does not exist");
  if (fs::exists(o.output, ec)) {
    for (const std::string& input : {o.weights, o.interpolate_from}) {
      RCM_CHECK(input.empty() || !fs::equivalent(input, o.output, ec),
                "refusing to write --output over the input ", input);
    }
    RCM_CHECK(o.force, "output ", o.output, " exists; pass --force to replace it");
  }
  const auto dir = fs::path(o.output).parent_path();
  RCM_CHECK(dir.empty() || fs::is_directory(dir), "cannot write ", o.output, ": folder ",
            dir.string(), " does not exist");
  RCM_CHECK(o.interpolate_from.empty() || fs::exists(o.interpolate_from, ec),
            "--interpolate-from file ", o.interpolate_from, " does not exist");
  std::map<std::string, std::string> metadata;
  std::string step = "?";
  try {
    const CheckpointInfo info = ReadCheckpointInfo(o.weights);
    step = std::to_string(info.step);
    metadata = info.metadata;
    metadata.erase("format");
  } catch (const Error&) {
    metadata = ReadSafetensorsMetadata(o.weights);  // already inference weights (header only)
  }
  // Inference weights exported again (a new calibration, an interpolation)
  // keep the step and the checkpoint they came from.
  const bool reexport = metadata.count("exported_from") > 0 && step == "?";
  if (reexport && metadata.count("step")) step = metadata["step"];
  RcmModel model = LoadRcmModel(o.weights);  // changed in place by --interpolate-from
  metadata["variant"] = VariantName(model->config.variant);
  metadata["step"] = step;
  if (!reexport) metadata["exported_from"] = fs::path(o.weights).filename().string();
  if (!o.interpolate_from.empty()) {
    const RcmModel base = LoadRcmModel(o.interpolate_from);
    RCM_CHECK(base->config.variant == model->config.variant, "--interpolate-from ",
              o.interpolate_from, " holds ", VariantName(base->config.variant),
              " weights but --weights ", o.weights, " holds ", VariantName(model->config.variant));
    InterpolateWeights(*model, *base, o.alpha, o.interpolate_from);
    std::ostringstream alpha;
    alpha << o.alpha;
    metadata["interpolated_from"] = fs::path(o.interpolate_from).filename().string();
    metadata["interpolation_alpha"] = alpha.str();
  }
  auto store = [&](const char* key, std::optional<float> v) {
    if (!v) return;
    std::ostringstream value;
    value << *v;  // shortest form that reads back: "0.1"
    metadata[key] = value.str();
  };
  store(kMatchThresholdKey, o.match_threshold);
  store(kMaxFineStdKey, o.max_fine_std);
  store(kZoomGapKey, o.zoom_gap);
  store(kEpipolarBandKey, o.epipolar_band);
  store(kPeakRatioKey, o.peak_ratio);
  if (o.rotation_search_below) {
    metadata[kRotationSearchBelowKey] = std::to_string(*o.rotation_search_below);
  }
  if (!o.source_offset.empty()) {
    const std::optional<std::array<float, 2>> offset = ParseSourceOffset(o.source_offset);
    if (!offset) {
      RCM_THROW("--source-offset takes EVEN,ODD (two numbers in [-1, 1], pixels), got '",
                o.source_offset, "'");
    }
    std::ostringstream value;
    value << (*offset)[0] << "," << (*offset)[1];
    metadata[kSourceOffsetKey] = value.str();
  }
  // The calibration the file will carry, including entries kept from an
  // inference file given as input, checked as the matchers check it on load.
  ReadCalibration(metadata, o.output);
  ExportWeights(o.output, *model, metadata);
  auto named = [&](const char* key, const std::string& what) {
    return metadata.count(key) ? ", " + what + " " + metadata[key] : std::string();
  };
  const std::string mix =
      o.interpolate_from.empty()
          ? std::string()
          : ", " + metadata["interpolation_alpha"] + " of it and the rest of " +
                metadata["interpolated_from"];
  std::cout << "rcm export: " << VariantName(model->config.variant) << " weights (step " << step
            << mix << named(kMatchThresholdKey, "match threshold")
            << named(kMaxFineStdKey, "max fine std") << named(kZoomGapKey, "zoom gap")
            << named(kSourceOffsetKey, "source offset")
            << named(kEpipolarBandKey, "epipolar band") << named(kPeakRatioKey, "peak ratio")
            << named(kRotationSearchBelowKey, "rotation search below")
            << ") written to " << o.output << " (F16, " << fs::file_size(o.output) / 1000000
            << " MB)" << std::endl;
}

}  // namespace

void AddExportCommand(CLI::App& app) {
  auto o = std::make_shared<ExportOptions>();
  CLI::App* cmd = app.add_subcommand(kExportCommand.name, kExportCommand.description);
  cmd->add_option("--weights", o->weights, "checkpoint or weights (safetensors)")->required();
  cmd->add_option("--output", o->output, "F16 weights file to write")->required();
  cmd->add_option_function<float>(
         "--match-threshold", [o](float p) { o->match_threshold = p; },
         "the coarse match threshold these weights are calibrated for, stored in their "
         "metadata: rcm match, eval and sfm use it unless given --match-threshold")
      ->check(CLI::Range(0.0f, 0.999f));
  cmd->add_option_function<float>(
         "--max-fine-std", [o](float s) { o->max_fine_std = s; },
         "the fine-stage bound these weights are calibrated for (rcm match --max-fine-std), "
         "stored in their metadata: rcm match, eval and sfm apply it unless given "
         "--max-fine-std (0 there keeps every match)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option_function<float>(
         "--zoom-gap", [o](float g) { o->zoom_gap = g; },
         "the overlap zoom these weights are validated with (rcm match --zoom-gap), stored in "
         "their metadata: rcm match and eval (two images) run it unless given --zoom-gap "
         "(0: off; else > 1)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option_function<float>(
         "--epipolar-band", [o](float b) { o->epipolar_band = b; },
         "the epipolar-guided second pass these weights are validated with (rcm match "
         "--epipolar-band, network px), stored in their metadata: every RCM matcher runs it "
         "unless given --epipolar-band (0: off)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option_function<float>(
         "--peak-ratio", [o](float r) { o->peak_ratio = r; },
         "the assignment's ratio test these weights are validated with (rcm match "
         "--peak-ratio), stored in their metadata: every RCM matcher applies it unless given "
         "--peak-ratio (1: off)")
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option_function<int>(
         "--rotation-search-below", [o](int n) { o->rotation_search_below = n; },
         "the rotation search these weights are validated with (rcm match "
         "--rotation-search-below, epipolar inliers), stored in their metadata: rcm match and "
         "eval (two images) run it unless given --rotation-search-below (0: off)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--source-offset", o->source_offset,
                  "EVEN,ODD: the source offset these weights are calibrated for (rcm match "
                  "--source-offset; scripts/measure_source_offset.py measures it), stored in "
                  "their metadata: every RCM matcher applies it unless given --source-offset");
  auto* from = cmd->add_option("--interpolate-from", o->interpolate_from,
                                "weights of the same variant (usually those --weights was "
                                "fine-tuned from): write (1 - alpha) * these + alpha * --weights "
                                "(WiSE-FT's weight-space interpolation)");
  cmd->add_option("--alpha", o->alpha, "with --interpolate-from: the share of --weights")
      ->check(CLI::Range(0.0, 1.0))
      ->needs(from);
  cmd->add_flag("--force", o->force, "replace an existing --output");
  cmd->callback([o] { RunExport(*o); });
}

}  // namespace rcm
