// The pose pairs-file parser (SuperGlue's format: name0 name1 rot0 rot1 K0 K1 T).
#include <cstdint>

#include "fuzz_util.h"
#include "rcm/eval/pose_benchmark.h"
#include "rcm/util/check.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    (void)rcm::ReadPosePairs(rcm::fuzz::WriteInput(data, size, "_pairs.txt"));
  } catch (const rcm::Error&) {
  }
  return 0;
}
