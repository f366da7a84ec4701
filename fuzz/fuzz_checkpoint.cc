// The checkpoint / weights loader: the header (format, step, options), then a
// strict load of the model tensors into RCM-Lite's names and shapes. The model
// is built once; every input either loads or throws rcm::Error.
#include <cstdint>
#include <string>

#include "rcm/io/safetensors.h"
#include "rcm/model/rcm_model.h"
#include "rcm/train/checkpoint.h"
#include "rcm/util/check.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static rcm::RcmModel model{rcm::ModelConfig(rcm::Variant::kRcmLite)};
  const std::string path = rcm::fuzz::WriteInput(data, size, ".safetensors");
  try {
    (void)rcm::ReadCheckpointInfo(path);
  } catch (const rcm::Error&) {
  }
  try {
    const auto tensors = rcm::ModelTensors(
        rcm::ParseSafetensors(std::string(reinterpret_cast<const char*>(data), size), "fuzz")
            .tensors);
    rcm::LoadStateDict(*model, tensors, "fuzz");
  } catch (const rcm::Error&) {
  }
  return 0;
}
