#include "rcm/matching/image_set_matcher.h"

#include "rcm/matching/feature_matcher.h"
#include "rcm/matching/rcm_matcher.h"
#include "rcm/util/check.h"

namespace rcm {

void ImageSetMatcherOptions::Check() const {
  matcher.Check();
  RCM_CHECK(cache_images >= 1, "cache_images must be >= 1, got ", cache_images);
}

std::unique_ptr<ImageSetMatcher> CreateImageSetMatcher(const std::vector<std::string>& paths,
                                                       const ImageSetMatcherOptions& options) {
  options.Check();
  ImageSetMatcherOptions o = options;
  if (IsRcm(o.matcher.method)) {
    if (o.matcher.weights.empty()) o.matcher.weights = DefaultWeightsPath(o.matcher.method);
    return CreateRcmImageSetMatcher(paths, o);
  }
  return CreateFeatureImageSetMatcher(paths, o);
}

}  // namespace rcm
