#include "rcm/matching/image_set_matcher.h"

#include "rcm/matching/feature_matcher.h"
#include "rcm/matching/learned_matchers.h"
#include "rcm/util/check.h"

namespace rcm {

void ImageSetMatcherOptions::Check() const {
  matcher.Check();
  RCM_CHECK(cache_images >= 1, "cache_images must be >= 1, got ", cache_images);
  // The set matchers run the overlap zoom for RCM only, and no scale or rotation search.
  RCM_CHECK(IsRcm(matcher.method) || !matcher.zoom_gap || *matcher.zoom_gap == 0.f,
            "the overlap zoom (zoom_gap, --zoom-gap) over a set of images runs with rcm and "
            "rcm-lite only, not ", MatcherMethodName(matcher.method));
  RCM_CHECK(matcher.scale_search.empty(),
            "the scale search (--scale-search) matches two images; an image set matcher has none");
  // The weights' own rotation_search_below is not run over a set (its
  // extractions are reused as given); an explicit one is refused.
  RCM_CHECK(!matcher.rotation_search_below || *matcher.rotation_search_below == 0,
            "the rotation search (--rotation-search-below) matches two images; an image set "
            "matcher has none");
}

const std::string& ImagePath(const std::vector<std::string>& paths, int i) {
  RCM_CHECK(i >= 0 && i < static_cast<int>(paths.size()), "image index ", i, " out of range [0, ",
            paths.size(), ")");
  return paths[i];
}

std::unique_ptr<ImageSetMatcher> CreateImageSetMatcher(const std::vector<std::string>& paths,
                                                       const ImageSetMatcherOptions& options) {
  options.Check();
  ImageSetMatcherOptions o = options;
  if (TakesWeights(o.matcher.method) && o.matcher.weights.empty()) {
    o.matcher.weights = DefaultWeightsPath(o.matcher.method);
  }
  if (TakesWeights(o.matcher.method)) return LearnedMatchers().create_image_set_matcher(paths, o);
  return CreateFeatureImageSetMatcher(paths, o);
}

Matches ImageSetMatcher::MatchWithSourceKeypoints(int, int, const std::vector<Point2f>&) {
  RCM_THROW(Name(), " has no matching with given source keypoints (RCM's semi-sparse form only)");
}

}  // namespace rcm
