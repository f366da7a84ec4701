// Where the learned matchers come from. RCM, RCM-Lite and ALIKE run on
// LibTorch, whose libraries take about 0.5 s to load and initialise before any
// work. They live in rcm_learned (librcm_learned.so, built beside rcm_cv's
// library), which CreateMatcher and CreateImageSetMatcher load the first time
// a learned method is asked for, so that programs matching with SIFT, ORB or
// AKAZE never load LibTorch. A program that links rcm_learned itself gets the
// copy it already has.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "rcm/matching/image_set_matcher.h"
#include "rcm/matching/matcher.h"
#include "rcm/model/model_metadata.h"

namespace rcm {

struct LearnedMatcherFactories {
  // RCM, RCM-Lite, ALIKE-N or ALIKE-L as options.method says, with
  // options.weights set (CreateMatcher resolves the default).
  std::unique_ptr<Matcher> (*create_matcher)(const MatcherOptions& options);
  // The same for a set of images (CreateImageSetMatcher).
  std::unique_ptr<ImageSetMatcher> (*create_image_set_matcher)(
      const std::vector<std::string>& paths, const ImageSetMatcherOptions& options);
  // What an RCM weights file's metadata says it was calibrated for
  // (ReadCalibration; its header is read, not its tensors): CreateMatcher
  // takes the overlap zoom from it.
  Calibration (*read_calibration)(const std::string& weights);
};

// The C function that rcm_learned exports and that returns its factories
// (matching/learned_matchers_entry.cc). learned_matchers.cc opens the library
// by its SONAME, librcm_learned.so.MAJOR.MINOR, which the build defines.
inline constexpr char kLearnedMatchersEntry[] = "rcm_learned_matcher_factories";
using LearnedMatchersEntry = const LearnedMatcherFactories* (*)();

// Loads rcm_learned once per process (thread-safe) and returns its factories.
// Throws rcm::Error naming the library's path and the loader's reason when it
// cannot be loaded.
const LearnedMatcherFactories& LearnedMatchers();

}  // namespace rcm
