#include "rcm/model/model_metadata.h"

#include <exception>

#include "rcm/io/safetensors_metadata.h"
#include "rcm/util/check.h"

namespace rcm {

std::optional<float> CalibratedMatchThreshold(const std::map<std::string, std::string>& metadata,
                                              const std::string& source) {
  const auto it = metadata.find(kMatchThresholdKey);
  if (it == metadata.end()) return std::nullopt;
  float t = -1.f;
  std::size_t used = 0;
  try {
    t = std::stof(it->second, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  RCM_CHECK(used > 0 && used == it->second.size() && t >= 0.f && t < 1.f, source, ": metadata \"",
            kMatchThresholdKey, "\" must be a number in [0, 1), got \"", it->second, "\"");
  return t;
}

std::optional<float> ReadCalibratedMatchThreshold(const std::string& path) {
  return CalibratedMatchThreshold(ReadSafetensorsMetadata(path), path);
}

}  // namespace rcm
