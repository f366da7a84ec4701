// rcm sfm's text readers: ground-truth cameras.txt (rcm eval sfm), COLMAP's
// cameras/images/points3D.txt, and the pairs file, on the same input.
#include <cstdint>
#include <filesystem>

#include "fuzz_util.h"
#include "rcm/sfm/colmap_model.h"
#include "rcm/sfm/image_pairs.h"
#include "rcm/util/check.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  namespace fs = std::filesystem;
  const std::string path = rcm::fuzz::WriteInput(data, size, "_cameras.txt");
  try {
    (void)rcm::ReadGroundTruthCameras(path);
  } catch (const rcm::Error&) {
  }
  static const fs::path model = rcm::fuzz::ScratchFolder("model");
  for (const char* f : {"cameras.txt", "images.txt", "points3D.txt"}) {
    fs::copy_file(path, model / f, fs::copy_options::overwrite_existing);
  }
  try {
    (void)rcm::ReadColmapTextModel(model);
  } catch (const rcm::Error&) {
  }
  try {
    (void)rcm::SelectImagePairs({"a.png", "b.png", "c.png"}, path);
  } catch (const rcm::Error&) {
  }
  return 0;
}
