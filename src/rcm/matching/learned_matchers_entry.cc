// rcm_learned's entry point: the factories rcm_cv's LearnedMatchers() loads
// (rcm/matching/learned_matchers.h).
#include "rcm/matching/alike_matcher.h"
#include "rcm/matching/learned_matchers.h"
#include "rcm/matching/rcm_matcher.h"
#include "rcm/util/check.h"

namespace rcm {
namespace {

std::unique_ptr<Matcher> CreateLearnedMatcher(const MatcherOptions& options) {
  if (IsRcm(options.method)) return CreateRcmMatcher(options);
  RCM_CHECK(IsAlike(options.method), MatcherMethodName(options.method), " is not a learned method");
  return CreateAlikeMatcher(options);
}

std::unique_ptr<ImageSetMatcher> CreateLearnedImageSetMatcher(
    const std::vector<std::string>& paths, const ImageSetMatcherOptions& options) {
  if (IsRcm(options.matcher.method)) return CreateRcmImageSetMatcher(paths, options);
  RCM_CHECK(IsAlike(options.matcher.method), MatcherMethodName(options.matcher.method),
            " is not a learned method");
  return CreateAlikeImageSetMatcher(paths, options);
}

Calibration ReadWeightsCalibration(const std::string& weights) { return ReadCalibration(weights); }

}  // namespace
}  // namespace rcm

extern "C" const rcm::LearnedMatcherFactories* rcm_learned_matcher_factories() {
  static const rcm::LearnedMatcherFactories factories{&rcm::CreateLearnedMatcher,
                                                      &rcm::CreateLearnedImageSetMatcher,
                                                      &rcm::ReadWeightsCalibration};
  return &factories;
}
