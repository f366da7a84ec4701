// The safetensors reader on arbitrary bytes: every input either parses into
// tensors that match their header or throws rcm::Error; nothing else.
#include <cstdint>
#include <string>

#include "rcm/io/safetensors.h"
#include "rcm/util/check.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    const auto file = rcm::ParseSafetensors(std::string(reinterpret_cast<const char*>(data), size),
                                            "fuzz");
    for (const auto& [key, t] : file.tensors) {
      if (!t.defined() || key.empty()) __builtin_trap();
    }
  } catch (const rcm::Error&) {
  }
  return 0;
}
