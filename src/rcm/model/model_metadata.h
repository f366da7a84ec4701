// What travels with RCM weights besides their tensors: entries of the
// safetensors "__metadata__" that change how the weights are used. Today one:
// the coarse match threshold the weights were calibrated for, written by
// `rcm export --match-threshold` and used by the matchers when their options
// leave the threshold unset. No LibTorch here.
#pragma once

#include <map>
#include <optional>
#include <string>

namespace rcm {

// The metadata key of the calibrated match threshold.
inline constexpr char kMatchThresholdKey[] = "match_threshold";

// The calibrated threshold in `metadata`, or nullopt when it has none. A
// value that is not a number in [0, 1) is an rcm::Error naming `source` (the
// weights file), the key and the value.
std::optional<float> CalibratedMatchThreshold(const std::map<std::string, std::string>& metadata,
                                              const std::string& source);

// The same from a weights file's header (no tensors are read).
std::optional<float> ReadCalibratedMatchThreshold(const std::string& path);

}  // namespace rcm
