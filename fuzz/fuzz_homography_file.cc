// The HPatches folder reader's H_1_k parser (a 3×3 text matrix), and the
// folder walk with that file in a sequence.
#include <cstdint>
#include <filesystem>
#include <fstream>

#include "fuzz_util.h"
#include "rcm/eval/homography_benchmark.h"
#include "rcm/util/check.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  namespace fs = std::filesystem;
  const std::string h = rcm::fuzz::WriteInput(data, size, "_H_1_2");
  try {
    (void)rcm::ReadHomographyFile(h);
  } catch (const rcm::Error&) {
  }
  // A sequence folder: 1.png (an empty stand-in; never decoded here) and H_1_2.
  static const fs::path seq = [] {
    const fs::path dir = rcm::fuzz::ScratchFolder("seq");
    std::ofstream(dir / "1.png") << "x";
    return dir;
  }();
  fs::copy_file(h, seq / "H_1_2", fs::copy_options::overwrite_existing);
  try {
    (void)rcm::LoadHomographySequence(seq);
  } catch (const rcm::Error&) {
  }
  return 0;
}
