#include "rcm/matching/rcm_matcher.h"

#include "rcm/util/check.h"

namespace rcm {

// Placeholder until the network lands (issue 2).
std::unique_ptr<Matcher> CreateRcmMatcher(const MatcherOptions&) {
  RCM_THROW("RCM inference is not built yet");
}

}  // namespace rcm
