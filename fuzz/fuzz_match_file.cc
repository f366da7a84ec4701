// The match-file reader, text and JSON (the first byte picks which).
#include <cstdint>

#include "fuzz_util.h"
#include "rcm/matching/match_io.h"
#include "rcm/util/check.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const bool json = size > 0 && (data[0] == '{' || data[0] == '[');
  try {
    const auto f = rcm::ReadMatches(rcm::fuzz::WriteInput(data, size, json ? ".json" : ".txt"));
    if (f.matches.points1.size() != f.matches.size()) __builtin_trap();
  } catch (const rcm::Error&) {
  }
  return 0;
}
