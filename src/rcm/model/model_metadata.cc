#include "rcm/model/model_metadata.h"

#include <cmath>
#include <exception>

#include "rcm/io/safetensors_metadata.h"
#include "rcm/util/check.h"

namespace rcm {

namespace {

// metadata[key] as a whole-string number, or nullopt when absent; `ok` says
// which numbers are allowed, `allowed` names them in the error.
std::optional<float> MetadataNumber(const std::map<std::string, std::string>& metadata,
                                    const char* key, bool (*ok)(float), const char* allowed,
                                    const std::string& source) {
  const auto it = metadata.find(key);
  if (it == metadata.end()) return std::nullopt;
  float v = NAN;
  std::size_t used = 0;
  try {
    v = std::stof(it->second, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  RCM_CHECK(used > 0 && used == it->second.size() && ok(v), source, ": metadata \"", key,
            "\" must be ", allowed, ", got \"", it->second, "\"");
  return v;
}

}  // namespace

std::optional<float> CalibratedMatchThreshold(const std::map<std::string, std::string>& metadata,
                                              const std::string& source) {
  return MetadataNumber(
      metadata, kMatchThresholdKey, [](float t) { return t >= 0.f && t < 1.f; },
      "a number in [0, 1)", source);
}

std::optional<float> CalibratedMaxFineStd(const std::map<std::string, std::string>& metadata,
                                          const std::string& source) {
  return MetadataNumber(
      metadata, kMaxFineStdKey, [](float s) { return s >= 0.f && std::isfinite(s); },
      "a finite number >= 0", source);
}

std::optional<float> CalibratedZoomGap(const std::map<std::string, std::string>& metadata,
                                       const std::string& source) {
  return MetadataNumber(
      metadata, kZoomGapKey, [](float g) { return g == 0.f || (std::isfinite(g) && g > 1.f); },
      "0 (off) or a finite number > 1", source);
}

std::optional<float> CalibratedEpipolarBand(const std::map<std::string, std::string>& metadata,
                                            const std::string& source) {
  return MetadataNumber(
      metadata, kEpipolarBandKey, [](float b) { return b >= 0.f && std::isfinite(b); },
      "a finite number >= 0 (0: off)", source);
}

std::optional<float> CalibratedPeakRatio(const std::map<std::string, std::string>& metadata,
                                         const std::string& source) {
  return MetadataNumber(
      metadata, kPeakRatioKey, [](float r) { return r > 0.f && r <= 1.f; },
      "a number in (0, 1] (1: off)", source);
}

std::optional<std::array<float, 2>> CalibratedSourceOffset(
    const std::map<std::string, std::string>& metadata, const std::string& source) {
  const auto it = metadata.find(kSourceOffsetKey);
  if (it == metadata.end()) return std::nullopt;
  const std::optional<std::array<float, 2>> offset = ParseSourceOffset(it->second);
  RCM_CHECK(offset.has_value(), source, ": metadata \"", kSourceOffsetKey,
            "\" must be two numbers in [-1, 1], EVEN,ODD, got \"", it->second, "\"");
  return offset;
}

std::optional<int> CalibratedRotationSearchBelow(
    const std::map<std::string, std::string>& metadata, const std::string& source) {
  const std::optional<float> v = MetadataNumber(
      metadata, kRotationSearchBelowKey,
      [](float n) { return n >= 0.f && n <= 1e6f && std::floor(n) == n; },
      "a whole number >= 0 (0: off)", source);
  if (!v) return std::nullopt;
  return static_cast<int>(*v);
}

Calibration ReadCalibration(const std::map<std::string, std::string>& metadata,
                            const std::string& source) {
  return {CalibratedMatchThreshold(metadata, source), CalibratedMaxFineStd(metadata, source),
          CalibratedZoomGap(metadata, source),        CalibratedSourceOffset(metadata, source),
          CalibratedEpipolarBand(metadata, source),   CalibratedPeakRatio(metadata, source),
          CalibratedRotationSearchBelow(metadata, source)};
}

Calibration ReadCalibration(const std::string& path) {
  return ReadCalibration(ReadSafetensorsMetadata(path), path);
}

}  // namespace rcm
