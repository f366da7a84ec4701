// The RCM / RCM-Lite matcher behind the Matcher interface: converts OpenCV
// images to tensors, resizes or pads them, runs the network, maps points back.
#pragma once

#include <memory>

#include "rcm/matching/matcher.h"

namespace rcm {

// options.method must be kRcm or kRcmLite. Throws rcm::Error when the weights
// are missing, corrupt, or of the other variant.
std::unique_ptr<Matcher> CreateRcmMatcher(const MatcherOptions& options);

}  // namespace rcm
