// What travels with RCM weights besides their tensors: entries of the
// safetensors "__metadata__" that change how the weights are used: the coarse
// match threshold, the fine-stage bound (MatcherOptions::max_fine_std) and the
// overlap zoom (MatcherOptions::zoom_gap), the source offset
// (MatcherOptions::source_offset), the epipolar-guided pass
// (MatcherOptions::epipolar_band) and the assignment's ratio test
// (MatcherOptions::peak_ratio) and the rotation search
// (MatcherOptions::rotation_search_below) the weights were calibrated for, written by
// `rcm export --match-threshold / --max-fine-std / --zoom-gap /
// --source-offset / --epipolar-band / --peak-ratio /
// --rotation-search-below` and used by the matchers when their options leave them
// unset. No LibTorch here.
#pragma once

#include <array>
#include <map>
#include <optional>
#include <string>

#include "rcm/util/parse.h"

namespace rcm {

// The metadata key of the calibrated match threshold.
inline constexpr char kMatchThresholdKey[] = "match_threshold";

// The metadata key of the calibrated fine-stage bound.
inline constexpr char kMaxFineStdKey[] = "max_fine_std";

// The metadata key of the overlap zoom's scale gap (MatcherOptions::zoom_gap).
inline constexpr char kZoomGapKey[] = "zoom_gap";

// The metadata key of the epipolar-guided pass's band
// (MatcherOptions::epipolar_band), network pixels.
inline constexpr char kEpipolarBandKey[] = "epipolar_band";

// The metadata key of the assignment's ratio test (MatcherOptions::peak_ratio).
inline constexpr char kPeakRatioKey[] = "peak_ratio";

// The metadata key of the rotation search's gate
// (MatcherOptions::rotation_search_below): epipolar inliers, 0 off.
inline constexpr char kRotationSearchBelowKey[] = "rotation_search_below";

// The metadata key of the source offset (MatcherOptions::source_offset):
// "EVEN,ODD", pixels.
inline constexpr char kSourceOffsetKey[] = "source_offset";

// What a weights file was calibrated for; nullopt where it says nothing.
struct Calibration {
  std::optional<float> match_threshold;  // in [0, 1)
  std::optional<float> max_fine_std;     // >= 0 (0: every match)
  std::optional<float> zoom_gap;         // 0 (off) or > 1
  std::optional<std::array<float, 2>> source_offset;  // {even, odd}, each in [-1, 1]
  std::optional<float> epipolar_band;    // >= 0 px (0: off)
  std::optional<float> peak_ratio;       // in (0, 1] (1: off)
  std::optional<int> rotation_search_below;  // >= 0 epipolar inliers (0: off)
};

// The calibrated threshold in `metadata`, or nullopt when it has none. A
// value that is not a number in [0, 1) is an rcm::Error naming `source` (the
// weights file), the key and the value.
std::optional<float> CalibratedMatchThreshold(const std::map<std::string, std::string>& metadata,
                                              const std::string& source);

// The calibrated fine-stage bound in `metadata`, or nullopt; a value that is
// not a finite number >= 0 is an rcm::Error naming `source`, the key and the value.
std::optional<float> CalibratedMaxFineStd(const std::map<std::string, std::string>& metadata,
                                          const std::string& source);

// The overlap zoom's gap in `metadata`, or nullopt; a value that is not 0 or a
// finite number > 1 is an rcm::Error naming `source`, the key and the value.
std::optional<float> CalibratedZoomGap(const std::map<std::string, std::string>& metadata,
                                       const std::string& source);

// The epipolar-guided pass's band in `metadata`, or nullopt; a value that is
// not a finite number >= 0 is an rcm::Error naming `source`, the key and the value.
std::optional<float> CalibratedEpipolarBand(const std::map<std::string, std::string>& metadata,
                                            const std::string& source);

// The assignment's ratio test in `metadata`, or nullopt; a value that is not
// a number in (0, 1] is an rcm::Error naming `source`, the key and the value.
std::optional<float> CalibratedPeakRatio(const std::map<std::string, std::string>& metadata,
                                         const std::string& source);

// The rotation search's gate in `metadata`, or nullopt; a value that is not
// a whole number >= 0 is an rcm::Error naming `source`, the key and the value.
std::optional<int> CalibratedRotationSearchBelow(
    const std::map<std::string, std::string>& metadata, const std::string& source);

// The source offset in `metadata` ("EVEN,ODD"), or nullopt; anything but two
// comma-separated numbers in [-1, 1] is an rcm::Error naming `source`, the
// key and the value.
std::optional<std::array<float, 2>> CalibratedSourceOffset(
    const std::map<std::string, std::string>& metadata, const std::string& source);

// Whether a source offset {even, odd} is one: both in [-1, 1] px (NaN is not).
// MatcherOptions::Check and ParseSourceOffset both ask this.
inline bool IsSourceOffset(const std::array<float, 2>& offset) {
  return offset[0] >= -1.f && offset[0] <= 1.f && offset[1] >= -1.f && offset[1] <= 1.f;
}

// "EVEN,ODD" (two numbers in [-1, 1]) as {even, odd}; nullopt for anything
// else. Inline: the tools that parse --source-offset link no LibTorch.
inline std::optional<std::array<float, 2>> ParseSourceOffset(const std::string& text) {
  const std::size_t comma = text.find(',');
  if (comma == std::string::npos) return std::nullopt;
  const std::optional<double> even = ParseNumber(text.substr(0, comma));
  const std::optional<double> odd = ParseNumber(text.substr(comma + 1));
  if (!even || !odd) return std::nullopt;
  const std::array<float, 2> offset{static_cast<float>(*even), static_cast<float>(*odd)};
  if (!IsSourceOffset(offset)) return std::nullopt;
  return offset;
}

// All of them from `metadata` (errors name `source`), or from a weights file's
// header (no tensors are read).
Calibration ReadCalibration(const std::map<std::string, std::string>& metadata,
                            const std::string& source);
Calibration ReadCalibration(const std::string& path);

}  // namespace rcm
