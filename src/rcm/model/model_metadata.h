// What travels with RCM weights besides their tensors: entries of the
// safetensors "__metadata__" that change how the weights are used: the coarse
// match threshold, the fine-stage bound (MatcherOptions::max_fine_std) and the
// overlap zoom (MatcherOptions::zoom_gap) the weights were calibrated for,
// written by `rcm export --match-threshold / --max-fine-std / --zoom-gap` and used by the matchers when their options leave them
// unset. No LibTorch here.
#pragma once

#include <map>
#include <optional>
#include <string>

namespace rcm {

// The metadata key of the calibrated match threshold.
inline constexpr char kMatchThresholdKey[] = "match_threshold";

// The metadata key of the calibrated fine-stage bound.
inline constexpr char kMaxFineStdKey[] = "max_fine_std";

// The metadata key of the overlap zoom's scale gap (MatcherOptions::zoom_gap).
inline constexpr char kZoomGapKey[] = "zoom_gap";

// What a weights file was calibrated for; nullopt where it says nothing.
struct Calibration {
  std::optional<float> match_threshold;  // in [0, 1)
  std::optional<float> max_fine_std;     // >= 0 (0: every match)
  std::optional<float> zoom_gap;         // 0 (off) or > 1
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

// All three from `metadata` (errors name `source`), or from a weights file's
// header (no tensors are read).
Calibration ReadCalibration(const std::map<std::string, std::string>& metadata,
                            const std::string& source);
Calibration ReadCalibration(const std::string& path);

}  // namespace rcm
